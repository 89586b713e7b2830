//! A pass over URDF text before urdf-rs parses it: bounds the size and the element nesting
//! (urdf-rs and its XML layers recurse once per level, so a deeply nested document would
//! overflow the stack), and records what urdf-rs's defaults hide: which joints have a `<limit>`
//! element and which of its attributes are written.
//!
//! The scanner follows the tokenizer of the XML parser urdf-rs uses (RustyXML) construct by
//! construct (tags and their attributes, comments, CDATA, processing instructions, `DOCTYPE`),
//! so it never sees fewer levels than that parser builds. Where that parser would stop with a
//! syntax error, the scanner stops with one too, and nothing beyond it is parsed.

use crate::error::{KinematicsError, Result};

/// The largest URDF text accepted, in bytes (16 MiB).
///
/// Real descriptions, xacro output included, are well under a megabyte (meshes live in their own
/// files); parsing holds several copies of the document in memory, so a bound keeps a stray
/// multi-gigabyte input from exhausting it.
pub const MAX_URDF_BYTES: usize = 16 * 1024 * 1024;

/// The deepest element nesting accepted in a URDF, counting `<robot>` as depth 1.
///
/// Real URDFs nest fewer than 10 levels (`robot > link > collision > geometry > mesh` is 5;
/// Gazebo extensions add a few). The XML layers under urdf-rs recurse once per level, so
/// unbounded nesting would overflow the stack; 64 levels stay far within a 2 MiB thread stack.
pub const MAX_URDF_DEPTH: usize = 64;

/// Which attributes a `<limit>` element writes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct LimitAttrs {
    pub(crate) lower: bool,
    pub(crate) upper: bool,
    pub(crate) effort: bool,
    pub(crate) velocity: bool,
}

/// What the scan saw of one `<joint>` child of `<robot>`, in document order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct ScannedJoint {
    /// The joint's `<limit>` child, if it has one.
    pub(crate) limit: Option<LimitAttrs>,
}

/// The facts the scan records.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scan {
    /// The `<joint>` children of the root element, in document order (the order of
    /// `urdf_rs::Robot::joints`).
    pub(crate) joints: Vec<ScannedJoint>,
}

fn is_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\r' | b'\n')
}

/// The name without its namespace prefix.
fn local(name: &[u8]) -> &[u8] {
    match name.iter().rposition(|&c| c == b':') {
        Some(k) => &name[k + 1..],
        None => name,
    }
}

/// `find` in `b` at or after `from`: the index of the first occurrence.
fn find(b: &[u8], from: usize, pat: &[u8]) -> Option<usize> {
    b.get(from..)?
        .windows(pat.len())
        .position(|w| w == pat)
        .map(|k| from + k)
}

struct Scanner<'a> {
    b: &'a [u8],
    depth: usize,
    /// Whether the depth-2 element open now is a `<joint>`.
    in_joint: bool,
    scan: Scan,
}

enum Step {
    /// Go on at this byte index.
    Continue(usize),
    /// The root element closed, or the text ended inside a construct (the XML parser stops
    /// there too): nothing more is parsed.
    Done,
}

impl Scanner<'_> {
    fn line(&self, at: usize) -> usize {
        1 + self.b[..at.min(self.b.len())]
            .iter()
            .filter(|&&c| c == b'\n')
            .count()
    }

    fn malformed(&self, at: usize, what: &str) -> KinematicsError {
        KinematicsError::Urdf(urdf_rs::UrdfError::from(format!(
            "malformed XML at line {}: {what}",
            self.line(at)
        )))
    }

    /// An element starts (tag name `name`, `<` at `at`).
    fn open(&mut self, at: usize, name: &[u8]) -> Result<()> {
        self.depth += 1;
        if self.depth > MAX_URDF_DEPTH {
            return Err(KinematicsError::UrdfTooDeep {
                limit: MAX_URDF_DEPTH,
                line: self.line(at),
            });
        }
        if self.depth == 2 {
            self.in_joint = local(name) == b"joint";
            if self.in_joint {
                self.scan.joints.push(ScannedJoint::default());
            }
        }
        Ok(())
    }

    /// An element ends; `Done` when it was the root.
    fn close(&mut self, next: usize) -> Step {
        self.depth = self.depth.saturating_sub(1);
        if self.depth == 0 {
            Step::Done
        } else {
            Step::Continue(next)
        }
    }

    /// After `<?`: the instruction ends at the first `>` after a `?`.
    fn processing_instruction(&self, i: usize) -> Step {
        let Some(q) = self.b[i..].iter().position(|&c| c == b'?') else {
            return Step::Done;
        };
        match self.b[i + q..].iter().position(|&c| c == b'>') {
            Some(k) => Step::Continue(i + q + k + 1),
            None => Step::Done,
        }
    }

    /// After `<!` (`i` at the byte after `!`, `at` at the `<`): a comment, CDATA or DOCTYPE.
    fn markup_declaration(&self, at: usize, i: usize) -> Result<Step> {
        let b = self.b;
        let rest = &b[i..];
        if rest.starts_with(b"--") {
            // A comment ends at the first `--`, which must be followed by `>`.
            return Ok(match find(b, i + 2, b"--") {
                None => Step::Done,
                Some(k) => match b.get(k + 2) {
                    Some(b'>') => Step::Continue(k + 3),
                    Some(_) => return Err(self.malformed(k, "`--` inside a comment")),
                    None => Step::Done,
                },
            });
        }
        if rest.starts_with(b"[CDATA[") {
            return Ok(find(b, i + 7, b"]]>").map_or(Step::Done, |k| Step::Continue(k + 3)));
        }
        if rest.starts_with(b"DOCTYPE") {
            return match rest.get(7) {
                None => Ok(Step::Done),
                Some(&c) if is_space(c) => Ok(rest[8..]
                    .iter()
                    .position(|&c| c == b'>')
                    .map_or(Step::Done, |k| Step::Continue(i + 8 + k + 1))),
                Some(_) => Err(self.malformed(at, "invalid DOCTYPE")),
            };
        }
        // A prefix of one of the above cut short by the end of the text parses no further.
        let prefix_of = |full: &[u8]| rest.len() < full.len() && full.starts_with(rest);
        if prefix_of(b"--") || prefix_of(b"[CDATA[") || prefix_of(b"DOCTYPE") {
            return Ok(Step::Done);
        }
        Err(self.malformed(at, "`<!` starts neither a comment, CDATA nor a DOCTYPE"))
    }

    /// After `</`: the name runs to a space or `>`; spaces may follow it, then `>`.
    fn end_tag(&mut self, at: usize, i: usize) -> Result<Step> {
        let b = self.b;
        let Some(k) = b[i..].iter().position(|&c| is_space(c) || c == b'>') else {
            return Ok(Step::Done);
        };
        let mut j = i + k;
        while j < b.len() && is_space(b[j]) {
            j += 1;
        }
        match b.get(j) {
            None => Ok(Step::Done),
            Some(b'>') => Ok(self.close(j + 1)),
            Some(_) => Err(self.malformed(at, "expected `>` to close an end tag")),
        }
    }

    /// After `<` that starts an element (`i` at its first name byte, `at` at the `<`).
    fn start_tag(&mut self, at: usize, i: usize) -> Result<Step> {
        let b = self.b;
        // The first byte is part of the name whatever it is; the name runs to `/`, `>` or a space.
        let mut j = i + 1;
        while j < b.len() && !matches!(b[j], b'/' | b'>') && !is_space(b[j]) {
            j += 1;
        }
        let name = &b[i..j.min(b.len())];
        let is_limit = self.in_joint && self.depth == 2 && local(name) == b"limit";
        let mut attrs = LimitAttrs::default();
        // Attributes: name [spaces] `=` [spaces] quoted value, separated by optional spaces.
        loop {
            let Some(&c) = b.get(j) else {
                return Ok(Step::Done);
            };
            match c {
                b'>' => {
                    self.open(at, name)?;
                    if is_limit {
                        self.record_limit(attrs);
                    }
                    return Ok(Step::Continue(j + 1));
                }
                b'/' => {
                    return match b.get(j + 1) {
                        None => Ok(Step::Done),
                        Some(b'>') => {
                            self.open(at, name)?;
                            if is_limit {
                                self.record_limit(attrs);
                            }
                            Ok(self.close(j + 2))
                        }
                        Some(_) => Err(self.malformed(j, "expected `>` after `/` in a tag")),
                    };
                }
                c if is_space(c) => j += 1,
                _ => {
                    // An attribute name, up to `=`; spaces may only come between it and `=`.
                    let start = j;
                    let mut end = None;
                    while let Some(&c) = b.get(j) {
                        if c == b'=' {
                            break;
                        } else if is_space(c) {
                            end.get_or_insert(j);
                        } else if end.is_some() {
                            return Err(self.malformed(j, "space in an attribute name"));
                        }
                        j += 1;
                    }
                    if j >= b.len() {
                        return Ok(Step::Done);
                    }
                    let attr = &b[start..end.unwrap_or(j)];
                    j += 1;
                    while j < b.len() && is_space(b[j]) {
                        j += 1;
                    }
                    let Some(&quote) = b.get(j) else {
                        return Ok(Step::Done);
                    };
                    if quote != b'"' && quote != b'\'' {
                        return Err(self.malformed(j, "attribute value not in quotes"));
                    }
                    let Some(k) = b[j + 1..].iter().position(|&c| c == quote) else {
                        return Ok(Step::Done);
                    };
                    j += 1 + k + 1;
                    if is_limit {
                        match attr {
                            b"lower" => attrs.lower = true,
                            b"upper" => attrs.upper = true,
                            b"effort" => attrs.effort = true,
                            b"velocity" => attrs.velocity = true,
                            _ => {}
                        }
                    }
                }
            }
        }
    }

    fn record_limit(&mut self, attrs: LimitAttrs) {
        if let Some(joint) = self.scan.joints.last_mut() {
            joint.limit = Some(attrs);
        }
    }

    fn run(mut self) -> Result<Scan> {
        let b = self.b;
        let mut i = 0;
        // Text up to the next `<`, then the construct it starts.
        while let Some(k) = b[i..].iter().position(|&c| c == b'<') {
            let at = i + k;
            let step = match b.get(at + 1) {
                None => Step::Done,
                Some(b'?') => self.processing_instruction(at + 2),
                Some(b'!') => self.markup_declaration(at, at + 2)?,
                Some(b'/') => self.end_tag(at, at + 2)?,
                Some(_) => self.start_tag(at, at + 1)?,
            };
            match step {
                Step::Continue(next) => i = next,
                Step::Done => break,
            }
        }
        Ok(self.scan)
    }
}

/// Checks the size and nesting bounds ([`MAX_URDF_BYTES`], [`MAX_URDF_DEPTH`]) and records the
/// `<limit>` facts of the root's `<joint>` children.
pub(crate) fn scan(text: &str) -> Result<Scan> {
    if text.len() > MAX_URDF_BYTES {
        return Err(KinematicsError::UrdfTooLarge {
            bytes: text.len() as u64,
            limit: MAX_URDF_BYTES,
        });
    }
    Scanner {
        b: text.as_bytes(),
        depth: 0,
        in_joint: false,
        scan: Scan::default(),
    }
    .run()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn nested(depth: usize) -> String {
        format!("{}{}", "<a>".repeat(depth), "</a>".repeat(depth))
    }

    #[test]
    fn depth_is_bounded() {
        assert!(scan(&nested(MAX_URDF_DEPTH)).is_ok());
        assert!(matches!(
            scan(&nested(MAX_URDF_DEPTH + 1)),
            Err(KinematicsError::UrdfTooDeep { .. })
        ));
        // Self-closing elements count one level while they are open.
        let s = format!(
            "{}<b/>{}",
            "<a>".repeat(MAX_URDF_DEPTH),
            "</a>".repeat(MAX_URDF_DEPTH)
        );
        assert!(matches!(scan(&s), Err(KinematicsError::UrdfTooDeep { .. })));
        // Siblings do not add up.
        let s = format!("<r>{}</r>", "<a><b/></a>".repeat(10_000));
        assert!(scan(&s).is_ok());
    }

    #[test]
    fn markup_that_is_not_an_element_does_not_nest() {
        let deep = "<a>".repeat(100);
        for wrapped in [
            format!("<!-- {deep} -->"),
            format!("<![CDATA[{deep}]]>"),
            format!("<?pi {deep} ?>"),
            format!(r#"<x v="{deep}"/>"#),
            format!("<x v='{deep} \" >'/>"),
        ] {
            let s = format!("<?xml version='1.0'?><!DOCTYPE robot><r>{wrapped}</r>");
            assert!(scan(&s).is_ok(), "{s}");
        }
        // A quote outside an attribute value is no quote: the elements after it count.
        let s = format!("<r>\"{deep}\"</r>");
        assert!(matches!(scan(&s), Err(KinematicsError::UrdfTooDeep { .. })));
    }

    #[test]
    fn the_scan_stops_where_the_root_closes() {
        let s = format!("<r/>{}", "<a>".repeat(100));
        assert!(scan(&s).is_ok());
    }

    #[test]
    fn limits_are_recorded_per_joint() {
        let s = r#"<robot name="r">
            <joint name="a" type="revolute"><limit lower="-1" velocity = '1'/></joint>
            <transmission><joint name="a"/></transmission>
            <joint name="b" type="continuous"/>
            <joint name="c" type="revolute"><x><limit effort="1"/></x></joint>
            </robot>"#;
        let joints = scan(s).unwrap().joints;
        assert_eq!(
            joints,
            vec![
                ScannedJoint {
                    limit: Some(LimitAttrs {
                        lower: true,
                        velocity: true,
                        ..LimitAttrs::default()
                    })
                },
                ScannedJoint { limit: None },
                ScannedJoint { limit: None },
            ]
        );
    }

    #[test]
    fn oversized_text_is_an_error() {
        let s = " ".repeat(MAX_URDF_BYTES + 1);
        assert!(matches!(
            scan(&s),
            Err(KinematicsError::UrdfTooLarge { .. })
        ));
    }

    /// Wherever the scan reports a syntax error, urdf-rs fails too; wherever both succeed,
    /// they agree on the joints.
    #[test]
    fn the_scan_agrees_with_urdf_rs() {
        let base = crate::KUKA_IIWA_URDF;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let alphabet = b"<>/?!-[]\"'= \nabcDOCTYPE";
        for _ in 0..2000 {
            let mut bytes = base.as_bytes().to_vec();
            for _ in 0..rng.random_range(1..6) {
                let at = rng.random_range(0..bytes.len());
                bytes[at] = alphabet[rng.random_range(0..alphabet.len())];
            }
            let text = String::from_utf8_lossy(&bytes).into_owned();
            let parsed = urdf_rs::read_from_string(&text);
            match scan(&text) {
                Err(KinematicsError::Urdf(e)) => {
                    assert!(parsed.is_err(), "scan: {e}; urdf-rs accepted:\n{text}")
                }
                Err(e) => panic!("{e}"),
                Ok(s) => {
                    if let Ok(robot) = parsed {
                        assert_eq!(s.joints.len(), robot.joints.len(), "{text}");
                    }
                }
            }
        }
    }
}
