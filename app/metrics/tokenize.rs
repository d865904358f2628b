//! Tokenisation as coco-caption does it: Stanford's PTBTokenizer (`-preserveLines
//! -lowerCase`), then the punctuation tokens of `ptbtokenizer.py` dropped.

/// The tokens coco-caption removes after PTB tokenisation. Its list is upper case, so the
/// lower-cased bracket tokens (`-lrb-`, `-rrb-`) survive, as they do there.
const PUNCTUATION: &[&str] = &[
    "''", "'", "``", "`", "-LRB-", "-RRB-", "-LCB-", "-RCB-", ".", "?", "!", ",", ":", "-", "--",
    "...", ";",
];

/// Abbreviations whose final period belongs to the word.
const ABBREVIATIONS: &[&str] = &[
    "mr.", "mrs.", "ms.", "dr.", "st.", "jr.", "sr.", "vs.", "etc.", "approx.", "no.", "tbsp.",
    "tsp.", "oz.", "lb.", "lbs.", "min.", "mins.", "pt.", "qt.", "doz.",
];

/// Contraction endings split off as their own tokens, longest first.
const CONTRACTIONS: &[&str] = &["n't", "'ll", "'re", "'ve", "'s", "'d", "'m"];

/// Tokenises one line into lower-case PTB tokens without punctuation.
pub fn tokenize(line: &str) -> Vec<String> {
    let lower: std::borrow::Cow<str> = if line
        .bytes()
        .any(|b| !b.is_ascii() || b.is_ascii_uppercase())
    {
        line.to_lowercase().into()
    } else {
        line.into()
    };
    let mut tokens = Vec::new();
    for word in lower.split_whitespace() {
        split_word(word, &mut tokens);
    }
    tokens.retain(|t| !PUNCTUATION.contains(&t.as_str()));
    tokens
}

/// Tokenises and joins with single spaces: the form coco-caption hands to BLEU and METEOR.
pub fn tokenize_line(line: &str) -> String {
    simple_line(line).unwrap_or_else(|| tokenize(line).join(" "))
}

/// The tokens of a line of lower-case letters, spaces, commas and single hyphens (what action
/// sequences are), where tokenising only drops the commas and lone hyphens.
fn simple_line(line: &str) -> Option<String> {
    if !line
        .bytes()
        .all(|b| b.is_ascii_lowercase() || matches!(b, b' ' | b',' | b'-'))
        || line.contains("--")
    {
        return None;
    }
    let mut out = String::with_capacity(line.len());
    for token in line
        .split([' ', ','])
        .filter(|t| !t.is_empty() && *t != "-")
    {
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(token);
    }
    Some(out)
}

fn bracket(c: char) -> Option<&'static str> {
    Some(match c {
        '(' => "-lrb-",
        ')' => "-rrb-",
        '{' => "-lcb-",
        '}' => "-rcb-",
        '[' => "-lsb-",
        ']' => "-rsb-",
        _ => return None,
    })
}

fn split_word(word: &str, out: &mut Vec<String>) {
    // Plain words (letters, digits, single hyphens) are tokens as they are.
    if word.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') && !word.contains("--") {
        out.push(word.to_string());
        return;
    }
    let chars: Vec<char> = word.chars().collect();
    let mut current = String::new();
    let flush = |current: &mut String, out: &mut Vec<String>| {
        if !current.is_empty() {
            finish_word(std::mem::take(current), out);
        }
    };
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let prev_digit = i > 0 && chars[i - 1].is_ascii_digit();
        let next_digit = chars.get(i + 1).is_some_and(|n| n.is_ascii_digit());
        if let Some(b) = bracket(c) {
            flush(&mut current, out);
            out.push(b.to_string());
        } else if c == '"' {
            flush(&mut current, out);
            out.push(
                if current.is_empty() && out.is_empty() {
                    "``"
                } else {
                    "''"
                }
                .to_string(),
            );
        } else if matches!(c, ';' | '&' | '%' | '$' | '`')
            || (matches!(c, ',' | ':') && !(prev_digit && next_digit))
        {
            flush(&mut current, out);
            out.push(c.to_string());
        } else if c == '-' && chars.get(i + 1) == Some(&'-') {
            flush(&mut current, out);
            let mut dashes = String::new();
            while i < chars.len() && chars[i] == '-' {
                dashes.push('-');
                i += 1;
            }
            out.push(dashes);
            continue;
        } else if c == '.' && chars[i..].iter().collect::<String>().starts_with("...") {
            flush(&mut current, out);
            out.push("...".to_string());
            i += 3;
            continue;
        } else {
            current.push(c);
        }
        i += 1;
    }
    flush(&mut current, out);
}

/// Splits sentence punctuation and contractions off the end of a word.
fn finish_word(word: String, out: &mut Vec<String>) {
    let mut word = word;
    let mut trailing = Vec::new();
    loop {
        if let Some(stripped) = word.strip_suffix(['!', '?']) {
            trailing.push(word[stripped.len()..].to_string());
            word = stripped.to_string();
        } else if word.ends_with('.') && word.len() > 1 && !ABBREVIATIONS.contains(&word.as_str()) {
            let stem = &word[..word.len() - 1];
            if stem.contains('.') {
                // e.g. `e.g.`: the word keeps its periods.
                break;
            }
            trailing.push(".".to_string());
            word = stem.to_string();
        } else if word.ends_with('\'') && word.len() > 1 {
            trailing.push("'".to_string());
            word.pop();
        } else {
            break;
        }
    }
    if let Some(rest) = word
        .strip_prefix('\'')
        .filter(|r| !r.is_empty() && !is_contraction(&word))
    {
        out.push("`".to_string());
        word = rest.to_string();
    }
    if let Some(ending) = CONTRACTIONS
        .iter()
        .find(|e| word.len() > e.len() && word.ends_with(*e))
    {
        let stem = word[..word.len() - ending.len()].to_string();
        out.push(stem);
        out.push(ending.to_string());
    } else if !word.is_empty() {
        out.push(word);
    }
    out.extend(trailing.into_iter().rev());
}

fn is_contraction(word: &str) -> bool {
    CONTRACTIONS.contains(&word)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_ptb_on_action_sequences() {
        assert_eq!(
            tokenize_line("Turn-on tap, take celery, pour celery pan"),
            "turn-on tap take celery pour celery pan"
        );
        assert_eq!(tokenize_line("take board:chopping"), "take board chopping");
    }

    #[test]
    fn simple_lines_take_the_short_path_to_the_same_tokens() {
        for line in [
            "take bowl, pour milk bowl",
            "a - b,c ,, -x y- ",
            "turn-on tap,wash celery",
            "",
        ] {
            assert_eq!(
                simple_line(line).unwrap(),
                tokenize(line).join(" "),
                "{line:?}"
            );
        }
        assert!(simple_line("Take bowl").is_none());
        assert!(simple_line("a -- b").is_none());
    }

    #[test]
    fn matches_ptb_on_captions() {
        // Outputs of Stanford PTBTokenizer 3.4.1 (-preserveLines -lowerCase) after coco's filter.
        assert_eq!(
            tokenize_line("Take the bowl, then pour milk: juice:orange and turn-on tap."),
            "take the bowl then pour milk juice orange and turn-on tap"
        );
        assert_eq!(
            tokenize_line(
                "I don't like it's (hot) food... \"quoted\" -- dash e.g. Mr. Smith went home. Then 3.5 kg"
            ),
            "i do n't like it 's -lrb- hot -rrb- food quoted dash e.g. mr. smith went home then 3.5 kg"
        );
        assert_eq!(
            tokenize_line("A,B;C!D?E a/b x&y 100% $5"),
            "a b c!d?e a/b x & y 100 % $ 5"
        );
    }
}
