//! Kitchen-bench's task templates: the bundled kitchen's three tasks and variants of them
//! (other objects, other orders, fewer or more steps), and the words people use for each
//! step in the three data styles: short EPIC-like narrations, free YouCookII-like captions.

use rand::seq::IndexedRandom;
use rand::{Rng, RngCore};

/// One task a kitchen-bench video shows.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskTemplate {
    pub name: &'static str,
    /// The steps as the planner takes them (class keys; `juice:orange` names one object).
    pub steps: &'static [&'static str],
}

/// The templates: the kitchen's cereal, coffee and drinks tasks first, then variants. The
/// bowl is brought to the workbench before anything is poured into it (the robot cannot
/// pour into it where it stands).
pub const TEMPLATES: &[TaskTemplate] = &[
    t(
        "cereal",
        &["put bowl", "pour cereal bowl", "pour milk bowl"],
    ),
    t("coffee", &["pour coffee cup", "pour milk cup"]),
    t("drinks", &["put juice:orange tray", "put juice:apple tray"]),
    t(
        "cereal-milk-first",
        &["put bowl", "pour milk bowl", "pour cereal bowl"],
    ),
    t("cereal-dry", &["put bowl", "pour cereal bowl"]),
    t("milk-bowl", &["put bowl", "pour milk bowl"]),
    t(
        "cereal-and-coffee",
        &["put bowl", "pour cereal bowl", "pour coffee cup"],
    ),
    t("coffee-black", &["pour coffee cup"]),
    t("coffee-milk-first", &["pour milk cup", "pour coffee cup"]),
    t("coffee-served", &["pour coffee cup", "put cup tray"]),
    t("milk-cup", &["pour milk cup"]),
    t("orange-juice", &["pour juice:orange cup"]),
    t("milk-served", &["pour milk cup", "put cup tray"]),
    t(
        "orange-juice-served",
        &["pour juice:orange cup", "put cup tray"],
    ),
    t(
        "latte-served",
        &["pour coffee cup", "pour milk cup", "put cup tray"],
    ),
    t(
        "milk-coffee-served",
        &["pour milk cup", "pour coffee cup", "put cup tray"],
    ),
    t("orange-to-tray", &["put juice:orange tray"]),
    t("milk-to-tray", &["put milk tray"]),
    t("serve-cup", &["put cup tray"]),
    t(
        "breakfast",
        &["put bowl", "pour cereal bowl", "pour juice:orange cup"],
    ),
    t(
        "breakfast-milk",
        &["put bowl", "pour milk bowl", "pour coffee cup"],
    ),
    t(
        "coffee-and-juice",
        &["pour coffee cup", "put juice:apple tray"],
    ),
];

const fn t(name: &'static str, steps: &'static [&'static str]) -> TaskTemplate {
    TaskTemplate { name, steps }
}

/// How a video's words are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Style {
    /// EPIC-like: a head camera and short narrations, labelled with actions.
    Ego,
    /// YouCookII-like: third-person cameras and free captions, no action labels.
    Web,
    /// Both actions and captions, for validation and testing.
    Inhouse,
}

impl Style {
    pub fn name(self) -> &'static str {
        match self {
            Style::Ego => "ego",
            Style::Web => "web",
            Style::Inhouse => "inhouse",
        }
    }
}

/// The words for an object: the short form (narrations) and the phrases of free speech.
fn object_words(noun: &str) -> (&'static [&'static str], &'static [&'static str]) {
    match noun {
        "bowl" => (&["bowl"], &["the bowl", "the cereal bowl", "a bowl"]),
        "cereal" => (
            &["cereal"],
            &["the cereal", "some cereal", "the cereal box"],
        ),
        "milk" => (&["milk"], &["the milk", "some milk", "the milk carton"]),
        "cup" => (&["cup", "mug"], &["the cup", "the mug", "a cup"]),
        "coffee" => (
            &["coffee"],
            &["the coffee", "some coffee", "the coffee pot"],
        ),
        "tray" => (&["tray"], &["the tray", "the serving tray"]),
        "juice:orange" => (
            &["orange juice", "juice"],
            &[
                "the orange juice",
                "some orange juice",
                "the orange juice bottle",
            ],
        ),
        "juice:apple" => (
            &["apple juice", "juice"],
            &[
                "the apple juice",
                "some apple juice",
                "the apple juice bottle",
            ],
        ),
        "juice" => (
            &["juice"],
            &["the juice", "the other juice", "the juice bottle"],
        ),
        _ => (&["thing"], &["the thing"]),
    }
}

/// One of several forms, chosen by `rng`.
fn one_of(forms: &[String], rng: &mut dyn RngCore) -> String {
    forms.choose(rng).cloned().unwrap_or_default()
}

/// One of an object's words, or its class key when it has none.
fn word(words: &[&str], noun: &str, rng: &mut dyn RngCore) -> String {
    words.choose(rng).copied().unwrap_or(noun).to_string()
}

/// A short narration of a step, as EPIC's narrators speak (`pour milk into bowl`).
pub fn narration(step: &str, rng: &mut impl Rng) -> String {
    let words: Vec<&str> = step.split_whitespace().collect();
    let short = |noun: &str, rng: &mut dyn RngCore| word(object_words(noun).0, noun, rng);
    match words.as_slice() {
        ["put", x] => {
            let x = short(x, rng);
            one_of(
                &[
                    format!("put {x} down"),
                    format!("put down {x}"),
                    format!("place {x}"),
                ],
                rng,
            )
        }
        ["put", x, y] => {
            let (x, y) = (short(x, rng), short(y, rng));
            one_of(
                &[
                    format!("put {x} on {y}"),
                    format!("place {x} onto {y}"),
                    format!("put {x} onto {y}"),
                ],
                rng,
            )
        }
        ["pour", x, y] => {
            let (x, y) = (short(x, rng), short(y, rng));
            one_of(
                &[
                    format!("pour {x} into {y}"),
                    format!("pour {x} in {y}"),
                    format!("pour {x} into {y}"),
                ],
                rng,
            )
        }
        _ => step.replace(':', " "),
    }
}

/// A free caption of a step, as a cooking video's presenter says it (`now pour some milk
/// over the cereal`).
pub fn caption(step: &str, previous: Option<&str>, rng: &mut impl Rng) -> String {
    let words: Vec<&str> = step.split_whitespace().collect();
    let phrase = |noun: &str, rng: &mut dyn RngCore| word(object_words(noun).1, noun, rng);
    let opener = match previous {
        None => ["first", "to start", "", "okay"]
            .choose(rng)
            .copied()
            .unwrap_or(""),
        Some(_) => ["now", "then", "next", "after that", ""]
            .choose(rng)
            .copied()
            .unwrap_or(""),
    };
    let body = match words.as_slice() {
        ["put", x] => {
            let x = phrase(x, rng);
            one_of(
                &[
                    format!("set {x} on the table"),
                    format!("place {x} in front of you"),
                    format!("put {x} on the counter"),
                ],
                rng,
            )
        }
        ["put", x, y] => {
            let (x, y) = (phrase(x, rng), phrase(y, rng));
            one_of(
                &[
                    format!("put {x} on {y}"),
                    format!("set {x} onto {y}"),
                    format!("move {x} over to {y}"),
                ],
                rng,
            )
        }
        ["pour", x, y] => {
            let into_bowl = *y == "bowl";
            let (x, y) = (phrase(x, rng), phrase(y, rng));
            let over = if into_bowl && previous.is_some_and(|p| p.contains("cereal")) {
                "over the cereal".to_string()
            } else {
                format!("into {y}")
            };
            one_of(
                &[
                    format!("pour {x} {over}"),
                    format!("add {x} to {y}"),
                    format!("fill {y} with {x}"),
                ],
                rng,
            )
        }
        _ => step.replace(':', " "),
    };
    if opener.is_empty() {
        body
    } else {
        format!("{opener} {body}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steps::{Lexicon, Vocabulary, format_class_steps, parse_steps};
    use rand::SeedableRng;

    #[test]
    fn there_are_twenty_templates_over_the_kitchen_vocabulary() {
        assert!(TEMPLATES.len() >= 20);
        let vocab = Vocabulary::kitchen();
        let mut names = std::collections::HashSet::new();
        for t in TEMPLATES {
            assert!(names.insert(t.name), "{} twice", t.name);
            parse_steps(&t.steps.join(", "), &vocab).unwrap();
        }
    }

    #[test]
    fn narrations_read_back_as_their_steps() {
        // The dictionary parser reads every short narration as the step it narrates.
        let vocab = Vocabulary::kitchen();
        let lexicon = Lexicon::new(&vocab);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for t in TEMPLATES {
            for step in t.steps {
                for _ in 0..5 {
                    let text = narration(step, &mut rng);
                    let want = format_class_steps(&parse_steps(step, &vocab).unwrap());
                    let got = format_class_steps(&lexicon.parse(&text));
                    // The short form of a juice is "juice": the class, not the instance.
                    assert_eq!(got, want, "{step} narrated as '{text}'");
                }
            }
        }
        let c = caption("pour milk bowl", Some("pour cereal bowl"), &mut rng);
        assert!(c.contains("milk"), "{c}");
    }
}
