//! Best-effort `file:line` for a dotted key: a line scanner that understands table
//! headers, array-of-tables headers and dotted keys, enough to point at the line an error
//! is about. (Values set inside inline tables are found at their parent's line.)

/// One path segment: a name and, for arrays, an index.
#[derive(Debug, Clone, PartialEq)]
struct Seg {
    name: String,
    index: Option<usize>,
}

/// `world.obstacles[1].radius` → world, obstacles[1], radius.
fn parse_target(key: &str) -> Vec<Seg> {
    key.split('.')
        .flat_map(|part| {
            // `points[3][1]` → points[3] then nameless [1] (ignored for matching).
            let mut segs = Vec::new();
            let mut pieces = part.split('[');
            let name = pieces.next().unwrap_or("").to_string();
            let mut index = None;
            for p in pieces {
                if index.is_none() {
                    index = p.trim_end_matches(']').parse().ok();
                }
            }
            segs.push(Seg { name, index });
            segs
        })
        .filter(|s| !s.name.is_empty())
        .collect()
}

/// Split a TOML key (`a.b`, `"a".b`) into bare names.
fn split_key(k: &str) -> Vec<String> {
    k.split('.')
        .map(|s| s.trim().trim_matches('"').trim_matches('\'').to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// How many leading segments of `target` the candidate path matches, and whether it
/// matches all of them.
fn matched(candidate: &[Seg], target: &[Seg]) -> Option<usize> {
    if candidate.len() > target.len() {
        return None;
    }
    for (c, t) in candidate.iter().zip(target) {
        if c.name != t.name {
            return None;
        }
        if let (Some(a), Some(b)) = (c.index, t.index) {
            if a != b {
                return None;
            }
        }
    }
    Some(candidate.len())
}

/// 1-based line of `key` in `text`: the line that sets it, or else the line of its
/// closest enclosing table or key that is written.
pub fn find_key_line(text: &str, key: &str) -> Option<usize> {
    let target = parse_target(key);
    if target.is_empty() {
        return None;
    }
    let mut header: Vec<Seg> = Vec::new();
    let mut array_counts: std::collections::HashMap<String, usize> = Default::default();
    let mut best: Option<(usize, usize)> = None; // (matched segments, line)
    let consider = |path: &[Seg], line: usize, best: &mut Option<(usize, usize)>| {
        if let Some(n) = matched(path, &target) {
            if best.is_none_or(|(m, _)| n > m) {
                *best = Some((n, line));
            }
        }
    };
    let mut in_multiline = false;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        // Skip the insides of multi-line strings: `"""` or `'''` toggles.
        let quotes = raw.matches("\"\"\"").count() + raw.matches("'''").count();
        if in_multiline {
            if quotes % 2 == 1 {
                in_multiline = false;
            }
            continue;
        }
        if quotes % 2 == 1 {
            in_multiline = true;
        }
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if let Some(rest) = line.strip_prefix("[[") {
            let name = rest.split("]]").next().unwrap_or("");
            let names = split_key(name);
            let count = array_counts.entry(names.join(".")).or_insert(0);
            let index = *count;
            *count += 1;
            let n = names.len();
            header = names
                .into_iter()
                .enumerate()
                .map(|(j, name)| Seg {
                    name,
                    index: (j + 1 == n).then_some(index),
                })
                .collect();
            consider(&header, line_no, &mut best);
        } else if let Some(rest) = line.strip_prefix('[') {
            let name = rest.split(']').next().unwrap_or("");
            header = split_key(name)
                .into_iter()
                .map(|name| Seg { name, index: None })
                .collect();
            consider(&header, line_no, &mut best);
        } else if let Some((k, _)) = line.split_once('=') {
            let mut path = header.clone();
            path.extend(
                split_key(k)
                    .into_iter()
                    .map(|name| Seg { name, index: None }),
            );
            consider(&path, line_no, &mut best);
        }
        if best.is_some_and(|(m, _)| m == target.len()) {
            break;
        }
    }
    best.map(|(_, line)| line)
}

/// 1-based (line, column) of byte offset `at` in `text`.
pub fn line_col(text: &str, at: usize) -> (usize, usize) {
    let mut at = at.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"duration = 10
# comment
[fluid]
gas_constant = 5
deployment_radius = 1.6

[[world.obstacles]]
shape = "circle"
radius = 1

[[world.obstacles]]
shape = "circle"
radius = -1
[robots]
placement = { kind = "list", points = [[0, 0]] }
radio.loss = 0.5
"#;

    #[test]
    fn finds_keys_headers_and_array_entries() {
        assert_eq!(find_key_line(TEXT, "duration"), Some(1));
        assert_eq!(find_key_line(TEXT, "fluid.gas_constant"), Some(4));
        // Not written: the enclosing table's header.
        assert_eq!(find_key_line(TEXT, "fluid.kappa"), Some(3));
        assert_eq!(find_key_line(TEXT, "world.obstacles[0].radius"), Some(9));
        assert_eq!(find_key_line(TEXT, "world.obstacles[1].radius"), Some(13));
        assert_eq!(find_key_line(TEXT, "robots.placement.points[0]"), Some(15));
        assert_eq!(find_key_line(TEXT, "robots.radio.loss"), Some(16));
        assert_eq!(find_key_line(TEXT, "sensing.rays"), None);
    }

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("é\nx", 1), (1, 1));
        assert_eq!(line_col("ab", 99), (1, 3));
    }
}
