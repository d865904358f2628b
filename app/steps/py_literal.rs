//! A parser for the Python-literal lists that EPIC-KITCHENS CSVs carry in their cells:
//! `['tap', 'tap:water']`, `["it's"]` and `[2, 14]`.

/// One element of a Python-literal list.
#[derive(Debug, Clone, PartialEq)]
pub enum PyItem {
    Str(String),
    Int(i64),
}

/// Parses a flat Python list of string or integer literals.
pub fn parse_list(text: &str) -> Result<Vec<PyItem>, String> {
    let mut chars = text.trim().chars().peekable();
    if chars.next() != Some('[') {
        return Err(format!(
            "expected a list starting with '[', found {:?}",
            text.trim()
        ));
    }
    let mut items = Vec::new();
    loop {
        skip_ws(&mut chars);
        match chars.peek().copied() {
            Some(']') => {
                chars.next();
                break;
            }
            Some(q @ ('\'' | '"')) => {
                chars.next();
                items.push(PyItem::Str(parse_quoted(&mut chars, q)?));
            }
            Some(c) if c == '-' || c.is_ascii_digit() => {
                let mut num = String::new();
                while let Some(&c) = chars.peek() {
                    if c == '-' || c.is_ascii_digit() {
                        num.push(c);
                        chars.next();
                    } else {
                        break;
                    }
                }
                let value = num
                    .parse::<i64>()
                    .map_err(|_| format!("bad integer {num:?} in list"))?;
                items.push(PyItem::Int(value));
            }
            Some(c) => return Err(format!("unexpected {c:?} in list")),
            None => return Err("list is not closed with ']'".to_string()),
        }
        skip_ws(&mut chars);
        match chars.next() {
            Some(',') => continue,
            Some(']') => break,
            Some(c) => return Err(format!("expected ',' or ']' in list, found {c:?}")),
            None => return Err("list is not closed with ']'".to_string()),
        }
    }
    skip_ws(&mut chars);
    if let Some(c) = chars.next() {
        return Err(format!("unexpected {c:?} after the list"));
    }
    Ok(items)
}

/// Parses a list that must hold only strings.
pub fn parse_str_list(text: &str) -> Result<Vec<String>, String> {
    parse_list(text)?
        .into_iter()
        .map(|item| match item {
            PyItem::Str(s) => Ok(s),
            PyItem::Int(i) => Err(format!("expected a string in list, found {i}")),
        })
        .collect()
}

/// Parses a list that must hold only integers.
pub fn parse_int_list(text: &str) -> Result<Vec<i64>, String> {
    parse_list(text)?
        .into_iter()
        .map(|item| match item {
            PyItem::Int(i) => Ok(i),
            PyItem::Str(s) => Err(format!("expected an integer in list, found {s:?}")),
        })
        .collect()
}

fn skip_ws(chars: &mut std::iter::Peekable<std::str::Chars<'_>>) {
    while chars.peek().is_some_and(|c| c.is_whitespace()) {
        chars.next();
    }
}

fn parse_quoted(
    chars: &mut std::iter::Peekable<std::str::Chars<'_>>,
    quote: char,
) -> Result<String, String> {
    let mut out = String::new();
    loop {
        match chars.next() {
            Some('\\') => match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some(c) => out.push(c),
                None => return Err("unterminated string in list".to_string()),
            },
            Some(c) if c == quote => return Ok(out),
            Some(c) => out.push(c),
            None => return Err("unterminated string in list".to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_strings_ints_and_escapes() {
        assert_eq!(
            parse_str_list("['tap', 'tap:water', \"it's\", 'a\\'b']").unwrap(),
            vec!["tap", "tap:water", "it's", "a'b"]
        );
        assert_eq!(parse_int_list("[2, 14,3]").unwrap(), vec![2, 14, 3]);
        assert_eq!(parse_str_list("[]").unwrap(), Vec::<String>::new());
        assert_eq!(parse_str_list("['a',]").unwrap(), vec!["a"]);
    }

    #[test]
    fn rejects_malformed_lists() {
        for bad in [
            "'tap'",
            "['tap'",
            "['tap' 'x']",
            "['tap'] x",
            "[tap]",
            "['unterminated]",
        ] {
            assert!(parse_list(bad).is_err(), "{bad}");
        }
        assert!(parse_int_list("['a']").is_err());
        assert!(parse_str_list("[1]").is_err());
    }
}
