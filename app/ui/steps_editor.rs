//! The steps editor of the selected segment: searchable verb and noun pickers over the
//! vocabulary (keys and EPIC `instances` synonyms), add, delete, reorder by drag, generate.

use egui::{Color32, RichText};

use super::shared::{Outbox, clock_text, parse_clock};
use crate::lesson::{Provenance, StepEntry};
use crate::model::lesson_gen::Streams;
use crate::session::{Command, Session};
use crate::steps::{Step, VocabClass, Vocabulary, WordKind, complete, parse_steps};

/// The most matches a picker lists.
const MAX_MATCHES: usize = 80;

/// Classes matching `filter` by key or instance, with the instance that matched.
pub fn matches<'a>(
    vocab: &'a Vocabulary,
    kind: WordKind,
    filter: &str,
) -> Vec<(&'a VocabClass, Option<&'a str>)> {
    let f = filter.trim().to_lowercase();
    let mut out = Vec::new();
    for c in vocab.classes(kind).classes() {
        if f.is_empty() || c.key.contains(&f) {
            out.push((c, None));
        } else if let Some(i) = c.instances.iter().find(|i| i.contains(&f)) {
            out.push((c, Some(i.as_str())));
        }
        if out.len() >= MAX_MATCHES {
            break;
        }
    }
    out
}

/// A combo box over the vocabulary with a search field. Returns the class key picked.
fn word_combo(
    ui: &mut egui::Ui,
    vocab: &Vocabulary,
    kind: WordKind,
    id: egui::Id,
    current: &str,
) -> Option<String> {
    let mut picked = None;
    let combo = egui::ComboBox::from_id_salt(id)
        .selected_text(current)
        .width(if kind == WordKind::Verb { 92.0 } else { 100.0 })
        .height(260.0)
        .show_ui(ui, |ui| {
            let filter_id = id.with("filter");
            let mut filter: String = ui.data_mut(|d| d.get_temp(filter_id).unwrap_or_default());
            let edit = ui.add(
                egui::TextEdit::singleline(&mut filter)
                    .hint_text("search (synonyms too)")
                    .desired_width(180.0),
            );
            edit.request_focus();
            ui.data_mut(|d| d.insert_temp(filter_id, filter.clone()));
            let found = matches(vocab, kind, &filter);
            if found.is_empty() {
                ui.label(RichText::new("no match").weak());
            }
            for (class, via) in found {
                let label = match via {
                    Some(i) => format!("{}  ({i})", class.key),
                    None => class.key.clone(),
                };
                if ui
                    .selectable_label(class.key == current, label)
                    .on_hover_text(format!(
                        "{} #{}: {}",
                        class.category,
                        class.id,
                        class.instances.join(", ")
                    ))
                    .clicked()
                {
                    picked = Some(class.key.clone());
                    ui.data_mut(|d| d.remove::<String>(filter_id));
                }
            }
        });
    let name = if kind == WordKind::Verb {
        "verb"
    } else {
        "noun"
    };
    super::shared::name_combo(&combo.response, &format!("{name} {current}"), current);
    picked
}

/// The alternatives shown under an unsure step (the rest are in its … menu).
const SHOWN_ALTERNATIVES: usize = 3;

/// A probability as a whole percentage, `41 %`.
fn percent(p: f32) -> String {
    format!("{:.0} %", p * 100.0)
}

/// The model's probability of a step (marked where it is below `below`) and a menu of its
/// alternatives; a pick is `(step, alternative)` in `chosen`.
fn confidence_ui(
    ui: &mut egui::Ui,
    entry: &StepEntry,
    below: f32,
    k: usize,
    chosen: &mut Option<(usize, usize)>,
) {
    if let Some(p) = entry.confidence {
        let unsure = entry.is_unsure(below);
        let text = if unsure {
            RichText::new(format!("? {}", percent(p)))
                .strong()
                .color(ui.visuals().warn_fg_color)
        } else {
            RichText::new(percent(p)).small().weak()
        };
        let about = if unsure {
            format!(
                "unsure: the model gives this step {}, below {} (the threshold chosen for it); check it",
                percent(p),
                percent(below)
            )
        } else {
            format!("the model gives this step {}", percent(p))
        };
        ui.label(text).on_hover_text(about);
    }
    if entry.alternatives.is_empty() {
        return;
    }
    ui.menu_button("…", |ui| {
        ui.label(RichText::new("the model would also write").weak());
        for (a, alt) in entry.alternatives.iter().enumerate() {
            if ui
                .button(format!("{}  {}", alt.step, percent(alt.probability)))
                .clicked()
            {
                *chosen = Some((k, a));
            }
        }
    })
    .response
    .on_hover_text("other steps the model would write here");
}

fn badge(p: Provenance) -> (&'static str, Color32, &'static str) {
    match p {
        Provenance::Generated => (
            "G",
            Color32::from_rgb(90, 120, 200),
            "generated by the model",
        ),
        Provenance::Edited => (
            "E",
            Color32::from_rgb(210, 150, 40),
            "generated, then edited",
        ),
        Provenance::Manual => ("M", Color32::from_rgb(60, 160, 90), "written by a person"),
    }
}

/// The offer to restore an earlier session's unsaved edits (above either panel).
pub fn restore_prompt_ui(session: &Session, ui: &mut egui::Ui, out: &mut Outbox) {
    if session.pending_restore.is_some() {
        ui.group(|ui| {
            ui.label(RichText::new("Unsaved edits from an earlier session were found.").strong());
            ui.horizontal(|ui| {
                if ui.button("Restore them").clicked() {
                    out.push(Command::RestoreAutosave);
                }
                if ui.button("Discard").clicked() {
                    out.push(Command::DiscardAutosave);
                }
            });
        });
    }
}

/// The steps of the selected segment: each step's verb and nouns, reordering, adding,
/// deleting, and generating.
pub fn steps_ui(session: &Session, ui: &mut egui::Ui, out: &mut Outbox) {
    let Some(si) = session
        .selected
        .filter(|&i| i < session.doc.lesson().segments.len())
    else {
        ui.heading("Steps");
        ui.label("Select a segment on the timeline (or add one with A).");
        generate_ui(session, ui, None, out);
        return;
    };
    let seg = session.doc.lesson().segments[si].clone();
    ui.heading(format!(
        "Segment {} of {}",
        si + 1,
        session.doc.lesson().segments.len()
    ));
    span_fields_ui(ui, si, seg.start_secs, seg.end_secs, out);
    let subtitle = seg.subtitle.clone().or_else(|| {
        session
            .doc
            .cues()
            .map(|t| t.text_between(seg.start_secs, seg.end_secs))
            .filter(|t| !t.is_empty())
    });
    if let Some(s) = subtitle {
        ui.label(RichText::new(format!("“{s}”")).italics());
    }
    let mut caption = seg.caption.clone().unwrap_or_default();
    ui.horizontal(|ui| {
        ui.label("Caption");
        if ui
            .add(
                egui::TextEdit::singleline(&mut caption)
                    .char_limit(crate::limits::TEXT_CHARS)
                    .hint_text("what happens, in words")
                    .desired_width(f32::INFINITY),
            )
            .changed()
        {
            out.push(Command::SetCaption {
                segment: si,
                caption: (!caption.trim().is_empty()).then(|| caption.clone()),
            });
        }
    });
    ui.separator();
    typed_steps_ui(&session.vocab, ui, si, &seg.steps_text(), out);

    let vocab = &session.vocab;
    let workbench = session.workbench.as_deref();
    let mut change: Option<(usize, String)> = None;
    let mut delete: Option<usize> = None;
    let mut moved: Option<(usize, usize)> = None;
    let mut chosen: Option<(usize, usize)> = None;
    egui::ScrollArea::vertical()
        .max_height(ui.available_height() - 110.0)
        .show(ui, |ui| {
            for (k, entry) in seg.steps.iter().enumerate() {
                let row = ui.horizontal_wrapped(|ui| {
                    let handle_id = egui::Id::unique("sous").with(("drag step", si, k));
                    ui.dnd_drag_source(handle_id, k, |ui| {
                        ui.label(RichText::new("☰").weak())
                            .on_hover_text("drag to reorder");
                    });
                    let (letter, color, what) = badge(entry.provenance);
                    ui.label(RichText::new(letter).strong().color(color))
                        .on_hover_text(match &entry.model {
                            Some(m) => format!("{what} ({m})"),
                            None => what.to_string(),
                        });
                    confidence_ui(ui, entry, session.unsure_below, k, &mut chosen);
                    match Step::parse(&entry.step, vocab) {
                        Ok(step) => {
                            // A valid step the arm cannot perform here: say why.
                            if let Some(reason) = workbench.and_then(|wb| {
                                crate::motion::planner::unperformable(&wb.skills, &wb.scene, &step)
                            }) {
                                ui.label(RichText::new("⚠").color(ui.visuals().warn_fg_color))
                                    .on_hover_text(format!(
                                        "the arm cannot perform this step: {reason}"
                                    ));
                            }
                            let mut verb = step.verb.key.clone();
                            let mut nouns: Vec<String> =
                                step.nouns.iter().map(|n| n.name().to_string()).collect();
                            let mut changed = false;
                            if let Some(v) = word_combo(
                                ui,
                                vocab,
                                WordKind::Verb,
                                egui::Id::unique("sous").with(("verb", si, k)),
                                &verb,
                            ) {
                                verb = v;
                                changed = true;
                            }
                            let mut remove_noun = None;
                            for (j, noun) in nouns.iter_mut().enumerate() {
                                if let Some(n) = word_combo(
                                    ui,
                                    vocab,
                                    WordKind::Noun,
                                    egui::Id::unique("sous").with(("noun", si, k, j)),
                                    noun,
                                ) {
                                    *noun = n;
                                    changed = true;
                                }
                                if nouns_len_gt_one(&step)
                                    && ui
                                        .small_button("−")
                                        .on_hover_text("remove this noun")
                                        .clicked()
                                {
                                    remove_noun = Some(j);
                                }
                            }
                            if let Some(j) = remove_noun {
                                nouns.remove(j);
                                changed = true;
                            }
                            if ui.small_button("+").on_hover_text("add a noun").clicked() {
                                nouns.push(nouns.last().cloned().unwrap_or_else(|| "bowl".into()));
                                changed = true;
                            }
                            if changed {
                                change = Some((k, format!("{verb} {}", nouns.join(" "))));
                            }
                        }
                        Err(e) => {
                            let id = egui::Id::unique("sous").with(("raw", si, k));
                            let mut text: String = ui
                                .data_mut(|d| d.get_temp(id).unwrap_or_else(|| entry.step.clone()));
                            let r = ui
                                .add(
                                    egui::TextEdit::singleline(&mut text)
                                        .text_color(ui.visuals().error_fg_color)
                                        .desired_width(200.0),
                                )
                                .on_hover_text(e.to_string());
                            ui.data_mut(|d| d.insert_temp(id, text.clone()));
                            if r.lost_focus() && text != entry.step {
                                change = Some((k, text));
                                ui.data_mut(|d| d.remove::<String>(id));
                            }
                        }
                    }
                    ui.separator();
                    if ui.small_button("⏶").on_hover_text("move up").clicked() && k > 0 {
                        moved = Some((k, k - 1));
                    }
                    if ui.small_button("⏷").on_hover_text("move down").clicked()
                        && k + 1 < seg.steps.len()
                    {
                        moved = Some((k, k + 2));
                    }
                    if ui
                        .small_button("✖")
                        .on_hover_text("delete this step")
                        .clicked()
                    {
                        delete = Some(k);
                    }
                });
                // An unsure step's alternatives, one click each, under it.
                if entry.is_unsure(session.unsure_below) && !entry.alternatives.is_empty() {
                    ui.horizontal_wrapped(|ui| {
                        ui.label(RichText::new("or:").small().weak());
                        for (a, alt) in entry
                            .alternatives
                            .iter()
                            .enumerate()
                            .take(SHOWN_ALTERNATIVES)
                        {
                            if ui
                                .small_button(format!(
                                    "{} · {}",
                                    alt.step,
                                    percent(alt.probability)
                                ))
                                .on_hover_text("put this step in its place (Ctrl+Z undoes)")
                                .clicked()
                            {
                                chosen = Some((k, a));
                            }
                        }
                    });
                }
                // Why the step fails in the preview, under it.
                if let Some(v) =
                    session
                        .rehearsal
                        .verdict(session.doc.lesson(), session.selected, si, k)
                    && v.light == crate::session::rehearsal::Light::Failed
                {
                    let why = v.reason.as_deref().unwrap_or("failed in simulation");
                    let text = match &v.after {
                        Some(earlier) => format!("⚠ fails after '{earlier}' failed: {why}"),
                        None => format!("✖ {why}"),
                    };
                    ui.label(RichText::new(text).small().color(if v.after.is_some() {
                        ui.visuals().warn_fg_color
                    } else {
                        ui.visuals().error_fg_color
                    }));
                }
                if let Some(from) = row.response.dnd_release_payload::<usize>() {
                    let to = if *from < k { k + 1 } else { k };
                    moved = Some((*from, to));
                }
                if row.response.dnd_hover_payload::<usize>().is_some() {
                    ui.painter().hline(
                        row.response.rect.x_range(),
                        row.response.rect.top(),
                        egui::Stroke::new(2.0, ui.visuals().selection.stroke.color),
                    );
                }
            }
            if seg.steps.is_empty() {
                ui.label(RichText::new("No steps yet.").weak());
            }
        });
    if let Some((index, text)) = change {
        out.push(Command::SetStep {
            segment: si,
            index,
            text,
        });
    }
    if let Some(index) = delete {
        out.push(Command::DeleteStep { segment: si, index });
    }
    if let Some((index, alternative)) = chosen {
        out.push(Command::ChooseAlternative {
            segment: si,
            index,
            alternative,
        });
    }
    if let Some((from, to)) = moved {
        out.push(Command::MoveStep {
            segment: si,
            from,
            to,
        });
    }
    ui.horizontal(|ui| {
        if ui.button("➕ Add step").clicked() {
            let default = seg
                .steps
                .last()
                .map(|s| s.step.clone())
                .unwrap_or_else(|| "take bowl".into());
            out.push(Command::AddStep {
                segment: si,
                text: default,
            });
        }
        ui.label(
            RichText::new("G generated · E edited · M manual")
                .weak()
                .small(),
        );
    });
    ui.separator();
    generate_ui(session, ui, Some(si), out);
}

/// The most completions offered for a word.
const MAX_COMPLETIONS: usize = 8;

/// The segment's steps as one line of text (`pour milk bowl, put bowl`) with completion of
/// verbs and nouns (Tab or Enter accepts, Escape closes). Leaving the field or Enter sets
/// the steps; a step that does not parse is said under the field and the text is kept.
fn typed_steps_ui(
    vocab: &Vocabulary,
    ui: &mut egui::Ui,
    si: usize,
    current: &str,
    out: &mut Outbox,
) {
    let id = egui::Id::unique("sous").with(("typed steps", si));
    let draft_id = id.with("draft");
    let error_id = id.with("error");
    let mut text: String = ui
        .data(|d| d.get_temp(draft_id))
        .unwrap_or_else(|| current.to_string());
    let edit = egui::TextEdit::singleline(&mut text)
        .char_limit(crate::limits::TEXT_CHARS)
        .hint_text("type the steps: pour milk bowl, put bowl")
        .desired_width(f32::INFINITY);
    let output = egui::CompletionPopup::new(id)
        .word_boundary(|c| c.is_whitespace() || c == ',')
        .show(ui, edit, |query| {
            let start = (query.text.char_indices())
                .nth(query.word_range.start.0)
                .map_or(query.text.len(), |(b, _)| b);
            let kind = complete::kind_at(query.text, start);
            let found = complete::complete(vocab, kind, query.word, MAX_COMPLETIONS);
            // A word that is a key already needs no popup (Enter then sets the steps).
            if found
                .first()
                .is_some_and(|c| c.class.key == query.word.to_lowercase())
            {
                return Vec::new();
            }
            found
                .into_iter()
                .map(|c| {
                    let about = match c.via {
                        Some(via) => format!("{via} · {}", c.class.category),
                        None => c.class.category.clone(),
                    };
                    egui::Suggestion::new(format!("{} ", c.class.key)).description(about)
                })
                .collect()
        });
    let response = output.text_edit.response.response;
    response.widget_info(|| {
        let mut info = egui::WidgetInfo::text_edit(true, current, &text, "");
        info.label = Some("typed steps".into());
        info
    });
    if response.has_focus() {
        ui.data_mut(|d| d.insert_temp(draft_id, text.clone()));
    }
    if response.lost_focus() {
        if ui.input(|i| i.key_pressed(egui::Key::Escape)) {
            ui.data_mut(|d| {
                d.remove::<String>(draft_id);
                d.remove::<String>(error_id);
            });
            return;
        }
        match parse_steps(&text, vocab) {
            Ok(steps) => {
                ui.data_mut(|d| {
                    d.remove::<String>(draft_id);
                    d.remove::<String>(error_id);
                });
                let steps: Vec<String> = steps.iter().map(Step::to_string).collect();
                if steps.join(", ") != current {
                    out.push(Command::SetSteps { segment: si, steps });
                }
            }
            Err(e) => ui.data_mut(|d| {
                d.insert_temp(draft_id, text.clone());
                d.insert_temp(error_id, e.to_string());
            }),
        }
    }
    if let Some(e) = ui.data(|d| d.get_temp::<String>(error_id)) {
        ui.horizontal_wrapped(|ui| {
            ui.label(RichText::new(e).color(ui.visuals().error_fg_color));
            if ui
                .small_button("discard")
                .on_hover_text("forget the typed text")
                .clicked()
            {
                ui.data_mut(|d| {
                    d.remove::<String>(draft_id);
                    d.remove::<String>(error_id);
                });
            }
        });
    }
}

/// The segment's start and end as text fields: a time typed there (`1:23.5`, `83.5`) moves
/// the edge when the field is left or Enter is pressed; what cannot be read is said beside it.
fn span_fields_ui(ui: &mut egui::Ui, si: usize, start: f64, end: f64, out: &mut Outbox) {
    let error_id = egui::Id::unique("sous").with(("span error", si));
    let mut typed = [None, None];
    ui.horizontal(|ui| {
        for (k, (name, value)) in [("start", start), ("end", end)].into_iter().enumerate() {
            ui.label(RichText::new(name).weak());
            let id = egui::Id::unique("sous").with(("span field", si, k));
            let mut text: String =
                ui.data_mut(|d| d.get_temp(id).unwrap_or_else(|| clock_text(value)));
            let r = ui.add(
                egui::TextEdit::singleline(&mut text)
                    .id(id.with("edit"))
                    .desired_width(76.0)
                    .font(egui::TextStyle::Monospace),
            );
            r.widget_info(|| {
                let mut info = egui::WidgetInfo::text_edit(true, clock_text(value), &text, "");
                info.label = Some(format!("segment {name}"));
                info
            });
            if r.has_focus() || r.changed() {
                ui.data_mut(|d| d.insert_temp(id, text.clone()));
            }
            if r.lost_focus() {
                ui.data_mut(|d| d.remove::<String>(id));
                if text.trim() != clock_text(value) {
                    typed[k] = Some(parse_clock(&text));
                }
            }
        }
    });
    let (new_start, new_end) = match typed {
        [None, None] => {
            if let Some(e) = ui.data(|d| d.get_temp::<String>(error_id)) {
                ui.label(RichText::new(e).color(ui.visuals().error_fg_color));
            }
            return;
        }
        [a, b] => (a.unwrap_or(Ok(start)), b.unwrap_or(Ok(end))),
    };
    match (new_start, new_end) {
        (Ok(start), Ok(end)) => {
            ui.data_mut(|d| d.remove::<String>(error_id));
            out.push(Command::SetSegmentSpan {
                segment: si,
                start,
                end,
            });
        }
        (Err(e), _) | (_, Err(e)) => {
            ui.data_mut(|d| d.insert_temp(error_id, e.to_string()));
        }
    }
}

fn nouns_len_gt_one(step: &Step) -> bool {
    step.nouns.len() > 1
}

fn generate_ui(session: &Session, ui: &mut egui::Ui, segment: Option<usize>, out: &mut Outbox) {
    if let Some(job) = &session.generation {
        let progress = job.job.progress();
        ui.add(
            egui::ProgressBar::new(progress.fraction())
                .text(format!("generating: {}", progress.what))
                .animate(true),
        );
        if ui.button("Cancel").clicked() {
            out.push(Command::CancelGeneration);
        }
        return;
    }
    ui.horizontal(|ui| {
        let has_model = session.model_dir.is_some();
        let tip = if has_model {
            ""
        } else {
            "no model: start the studio with --model DIR"
        };
        if let Some(si) = segment
            && ui
                .add_enabled(has_model, egui::Button::new("✨ Generate this segment"))
                .on_disabled_hover_text(tip)
                .clicked()
        {
            out.push(Command::Generate {
                segment: Some(si),
                streams: Streams::All,
            });
        }
        if ui
            .add_enabled(
                has_model && !session.doc.lesson().segments.is_empty(),
                egui::Button::new("Generate all"),
            )
            .on_hover_text("segments with steps a person wrote or edited are kept")
            .on_disabled_hover_text(tip)
            .clicked()
        {
            out.push(Command::Generate {
                segment: None,
                streams: Streams::All,
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pickers_find_classes_by_synonym() {
        let vocab = Vocabulary::epic100();
        let found = matches(&vocab, WordKind::Verb, "pick-up");
        assert!(
            found
                .iter()
                .any(|(c, via)| c.key == "take" && *via == Some("pick-up")),
            "{found:?}"
        );
        let all = matches(&vocab, WordKind::Noun, "");
        assert!(!all.is_empty() && all.len() <= MAX_MATCHES);
        assert!(matches(&vocab, WordKind::Noun, "zzzz").is_empty());
    }
}
