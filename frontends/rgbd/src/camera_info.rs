//! ROS `camera_info` YAML (`camera.yaml`): read and write the camera intrinsics.
//!
//! Keys read: `image_width`, `image_height`, `camera_matrix` (`rows: 3`, `cols: 3`,
//! `data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]`), and optionally `camera_name`, `distortion_model` and
//! `distortion_coefficients` (`data: [...]`). Other keys (`rectification_matrix`,
//! `projection_matrix`, ...) are ignored. The [`Pinhole`] model has no distortion: ipercept expects
//! rectified images, and keeps the coefficients only so that a file survives a round trip.
//!
//! The parser is hand-written for the YAML subset these files use — block mappings by indentation,
//! flow sequences and mappings (`[1, 2]`, `{rows: 3, data: [..]}`, possibly over several lines),
//! block sequences of scalars (`- 1.0`), plain and quoted scalars, `#` comments — instead of a
//! general YAML crate, which would cost more to build than this whole frontend. Anchors, tags and
//! multi-document files are not supported and are reported as syntax errors or read as text.
//!
//! # Example
//! ```
//! use ipercept_rgbd::CameraInfo;
//! use vision_core::camera::Pinhole;
//! let info = CameraInfo::new(640, 480, Pinhole::new(525.0, 525.0, 319.5, 239.5).unwrap());
//! let yaml = info.to_yaml();
//! assert_eq!(CameraInfo::from_yaml_str(&yaml, "camera.yaml".as_ref()).unwrap(), info);
//! ```

use std::fs;
use std::path::{Path, PathBuf};

use vision_core::camera::Pinhole;

/// Distortion model written by [`CameraInfo::new`]: ROS's name for the 5-coefficient
/// Brown–Conrady model, here with all coefficients 0.
pub const DEFAULT_DISTORTION_MODEL: &str = "plumb_bob";

/// Why a `camera_info` YAML file cannot be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraInfoError {
    /// Reading or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system error.
        source: std::io::Error,
    },
    /// The text is not the YAML subset that camera_info files use.
    #[error("{}:{line}: {reason}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A required key is missing.
    #[error("{}: missing key `{key}`", path.display())]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key, dotted for nested keys (`camera_matrix.data`).
        key: String,
    },
    /// A key has a value that cannot be used (not a number, NaN or infinite, non-positive focal
    /// length, wrong matrix shape, ...).
    #[error("{}: `{key}`: {reason}", path.display())]
    InvalidValue {
        /// The file.
        path: PathBuf,
        /// The key, dotted for nested keys.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

/// The contents of a `camera_info` file that ipercept uses.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Image width in pixels (> 0).
    pub width: u32,
    /// Image height in pixels (> 0).
    pub height: u32,
    /// Intrinsics from `camera_matrix`.
    pub camera: Pinhole,
    /// `camera_name`, if given.
    pub camera_name: Option<String>,
    /// `distortion_model`, if given.
    pub distortion_model: Option<String>,
    /// `distortion_coefficients.data`, empty if not given; all finite.
    pub distortion_coefficients: Vec<f64>,
}

impl CameraInfo {
    /// A camera with no name and zero `plumb_bob` distortion.
    #[must_use]
    pub fn new(width: u32, height: u32, camera: Pinhole) -> Self {
        Self {
            width,
            height,
            camera,
            camera_name: None,
            distortion_model: Some(DEFAULT_DISTORTION_MODEL.into()),
            distortion_coefficients: vec![0.0; 5],
        }
    }

    /// Reads a `camera_info` YAML file.
    ///
    /// # Errors
    /// [`CameraInfoError::Io`], and as [`CameraInfo::from_yaml_str`].
    pub fn read(path: impl AsRef<Path>) -> Result<Self, CameraInfoError> {
        let path = path.as_ref();
        let text = fs::read_to_string(path).map_err(|source| CameraInfoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_yaml_str(&text, path)
    }

    /// Parses `camera_info` YAML text; `path` is only used to name the file in errors.
    ///
    /// # Errors
    /// [`CameraInfoError::Syntax`], [`CameraInfoError::MissingKey`] (`image_width`, `image_height`,
    /// `camera_matrix`, `camera_matrix.data`), [`CameraInfoError::InvalidValue`] (NaN or infinite
    /// numbers, non-positive sizes or focal lengths, a matrix that is not `[fx 0 cx; 0 fy cy; 0 0 1]`).
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self, CameraInfoError> {
        let root = parse_yaml(text, path)?;
        let fields = Fields { path, root: &root };
        let width = fields.size("image_width")?;
        let height = fields.size("image_height")?;
        let k = fields.matrix("camera_matrix", Some((3, 3)))?;
        let invalid = |reason: String| CameraInfoError::InvalidValue {
            path: path.to_path_buf(),
            key: "camera_matrix.data".into(),
            reason,
        };
        for (name, i) in [("fx", 0), ("fy", 4)] {
            if k[i] <= 0.0 {
                return Err(invalid(format!(
                    "focal length {name} = data[{i}] = {} must be positive",
                    k[i]
                )));
            }
        }
        for (i, want) in [(1, 0.0), (3, 0.0), (6, 0.0), (7, 0.0), (8, 1.0)] {
            if k[i] != want {
                return Err(invalid(format!(
                    "data[{i}] = {} must be {want}: only [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew) is supported",
                    k[i]
                )));
            }
        }
        let camera = Pinhole::new(k[0], k[4], k[2], k[5]).map_err(|e| invalid(e.to_string()))?;
        let distortion_coefficients = match fields.root_get("distortion_coefficients") {
            Some(_) => fields.matrix("distortion_coefficients", None)?,
            None => Vec::new(),
        };
        Ok(Self {
            width,
            height,
            camera,
            camera_name: fields.string("camera_name")?,
            distortion_model: fields.string("distortion_model")?,
            distortion_coefficients,
        })
    }

    /// The file's text: ROS `camera_info` YAML with `image_width`, `image_height`, `camera_name`
    /// and `distortion_model` when set, `camera_matrix`, `distortion_coefficients`, and the identity
    /// `rectification_matrix` and matching `projection_matrix` that ROS tools expect.
    /// [`CameraInfo::from_yaml_str`] reads it back identically.
    #[must_use]
    pub fn to_yaml(&self) -> String {
        let [fx, fy, cx, cy] = self.camera.intrinsics();
        let mut s = format!(
            "image_width: {}\nimage_height: {}\n",
            self.width, self.height
        );
        if let Some(name) = &self.camera_name {
            s += &format!("camera_name: {}\n", yaml_string(name));
        }
        s += &matrix_yaml(
            "camera_matrix",
            3,
            3,
            &[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        );
        if let Some(model) = &self.distortion_model {
            s += &format!("distortion_model: {}\n", yaml_string(model));
        }
        s += &matrix_yaml(
            "distortion_coefficients",
            1,
            self.distortion_coefficients.len(),
            &self.distortion_coefficients,
        );
        s += &matrix_yaml(
            "rectification_matrix",
            3,
            3,
            &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        );
        s += &matrix_yaml(
            "projection_matrix",
            3,
            4,
            &[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        );
        s
    }

    /// Writes [`CameraInfo::to_yaml`] to `path` (through a temporary file renamed into place).
    ///
    /// # Errors
    /// [`CameraInfoError::Io`].
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), CameraInfoError> {
        let path = path.as_ref();
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(path.file_name().unwrap_or_default());
        tmp_name.push(".tmp");
        let tmp = path.with_file_name(tmp_name);
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| CameraInfoError::Io { path: p, source }
        };
        fs::write(&tmp, self.to_yaml()).map_err(io(&tmp))?;
        fs::rename(&tmp, path).map_err(io(path))
    }
}

fn matrix_yaml(key: &str, rows: usize, cols: usize, data: &[f64]) -> String {
    let items: Vec<String> = data.iter().map(|v| format!("{v}")).collect();
    format!(
        "{key}:\n  rows: {rows}\n  cols: {cols}\n  data: [{}]\n",
        items.join(", ")
    )
}

/// A string as a YAML scalar: plain when that reads back unchanged, else double-quoted.
fn yaml_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/'))
        && !matches!(s, "null" | "Null" | "NULL" | "~" | "true" | "false")
        && !s.starts_with(['-', '.']);
    if plain {
        s.into()
    } else {
        let escaped: String = s
            .chars()
            .flat_map(|c| match c {
                '"' => vec!['\\', '"'],
                '\\' => vec!['\\', '\\'],
                '\n' => vec!['\\', 'n'],
                '\t' => vec!['\\', 't'],
                c => vec![c],
            })
            .collect();
        format!("\"{escaped}\"")
    }
}

// ---------------------------------------------------------------------------------------------
// Typed access to the parsed tree.

struct Fields<'a> {
    path: &'a Path,
    root: &'a Node,
}

impl Fields<'_> {
    fn root_get(&self, key: &str) -> Option<&Node> {
        self.root.get(key)
    }

    fn invalid(&self, key: &str, reason: String) -> CameraInfoError {
        CameraInfoError::InvalidValue {
            path: self.path.to_path_buf(),
            key: key.into(),
            reason,
        }
    }

    fn missing(&self, key: &str) -> CameraInfoError {
        CameraInfoError::MissingKey {
            path: self.path.to_path_buf(),
            key: key.into(),
        }
    }

    fn size(&self, key: &str) -> Result<u32, CameraInfoError> {
        let node = self.root_get(key).ok_or_else(|| self.missing(key))?;
        let text = node
            .scalar()
            .ok_or_else(|| self.invalid(key, "expected a number".into()))?;
        match text.parse::<u32>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(self.invalid(key, format!("`{text}` is not a positive integer"))),
        }
    }

    fn string(&self, key: &str) -> Result<Option<String>, CameraInfoError> {
        match self.root_get(key) {
            None => Ok(None),
            Some(node) => match node {
                Node::Scalar {
                    text,
                    quoted: false,
                } if is_null(text) => Ok(None),
                Node::Scalar { text, .. } => Ok(Some(text.clone())),
                _ => Err(self.invalid(key, "expected a string".into())),
            },
        }
    }

    /// Reads `{rows, cols, data}` under `key`; checks the shape against `shape` when given, and
    /// `rows * cols == data.len()` when both are present; every entry finite.
    fn matrix(
        &self,
        key: &str,
        shape: Option<(usize, usize)>,
    ) -> Result<Vec<f64>, CameraInfoError> {
        let node = self.root_get(key).ok_or_else(|| self.missing(key))?;
        if !matches!(node, Node::Map(..)) {
            return Err(self.invalid(key, "expected a mapping with rows, cols and data".into()));
        }
        let data_key = format!("{key}.data");
        let dim = |name: &str| -> Result<Option<usize>, CameraInfoError> {
            let full = format!("{key}.{name}");
            match node.get(name) {
                None => Ok(None),
                Some(n) => {
                    let t = n
                        .scalar()
                        .ok_or_else(|| self.invalid(&full, "expected an integer".into()))?;
                    t.parse()
                        .map(Some)
                        .map_err(|_| self.invalid(&full, format!("`{t}` is not an integer")))
                }
            }
        };
        let (rows, cols) = (dim("rows")?, dim("cols")?);
        let items = match node.get("data") {
            None => return Err(self.missing(&data_key)),
            Some(Node::Seq(items)) => items,
            Some(_) => return Err(self.invalid(&data_key, "expected a list of numbers".into())),
        };
        let mut data = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let text = item
                .scalar()
                .ok_or_else(|| self.invalid(&data_key, format!("data[{i}] is not a number")))?;
            let v = parse_yaml_float(text).ok_or_else(|| {
                self.invalid(&data_key, format!("data[{i}] = `{text}` is not a number"))
            })?;
            if !v.is_finite() {
                return Err(self.invalid(&data_key, format!("data[{i}] = `{text}` is not finite")));
            }
            data.push(v);
        }
        if let Some((want_rows, want_cols)) = shape {
            for (name, got, want) in [("rows", rows, want_rows), ("cols", cols, want_cols)] {
                if got.is_some_and(|g| g != want) {
                    return Err(self.invalid(
                        &format!("{key}.{name}"),
                        format!("must be {want}, found {}", got.unwrap_or_default()),
                    ));
                }
            }
            if data.len() != want_rows * want_cols {
                return Err(self.invalid(
                    &data_key,
                    format!(
                        "expected {} numbers, found {}",
                        want_rows * want_cols,
                        data.len()
                    ),
                ));
            }
        }
        if let (Some(r), Some(c)) = (rows, cols) {
            if r * c != data.len() {
                return Err(self.invalid(
                    &data_key,
                    format!("rows x cols = {r} x {c} but {} numbers", data.len()),
                ));
            }
        }
        Ok(data)
    }
}

fn is_null(s: &str) -> bool {
    matches!(s, "" | "~" | "null" | "Null" | "NULL")
}

/// A YAML 1.2 float or integer, including `.nan`, `.inf`, `-.inf` (which the caller then rejects).
fn parse_yaml_float(s: &str) -> Option<f64> {
    match s {
        ".nan" | ".NaN" | ".NAN" => Some(f64::NAN),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => Some(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => Some(f64::NEG_INFINITY),
        _ => s.parse().ok(),
    }
}

// ---------------------------------------------------------------------------------------------
// The YAML subset.

#[derive(Debug, Clone, PartialEq)]
enum Node {
    Scalar { text: String, quoted: bool },
    Seq(Vec<Node>),
    Map(Vec<(String, Node)>),
}

impl Node {
    fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    fn scalar(&self) -> Option<&str> {
        match self {
            Node::Scalar { text, .. } => Some(text),
            _ => None,
        }
    }
}

struct Line<'a> {
    number: usize,
    indent: usize,
    content: &'a str,
}

struct Parser<'a> {
    path: &'a Path,
    lines: Vec<Line<'a>>,
    next: usize,
}

/// Removes a `#` comment (at the start or after whitespace, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' && prev_space => return &line[..i],
            None => {}
        }
        prev_space = c.is_whitespace();
    }
    line
}

fn parse_yaml(text: &str, path: &Path) -> Result<Node, CameraInfoError> {
    let mut lines = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        let content = strip_comment(raw).trim_end();
        let trimmed = content.trim_start();
        if trimmed.is_empty() || (trimmed == "---" && lines.is_empty()) || trimmed.starts_with('%')
        {
            continue;
        }
        if content.starts_with('\t') {
            return Err(CameraInfoError::Syntax {
                path: path.to_path_buf(),
                line: number,
                reason: "tab indentation is not allowed in YAML".into(),
            });
        }
        lines.push(Line {
            number,
            indent: content.len() - trimmed.len(),
            content: trimmed,
        });
    }
    let mut p = Parser {
        path,
        lines,
        next: 0,
    };
    if p.lines.is_empty() {
        return Ok(Node::Map(Vec::new()));
    }
    let indent = p.lines[0].indent;
    let root = p.block_map(indent)?;
    if let Some(line) = p.lines.get(p.next) {
        return Err(p.syntax(line.number, "unexpected indentation".into()));
    }
    Ok(root)
}

impl Parser<'_> {
    fn syntax(&self, line: usize, reason: String) -> CameraInfoError {
        CameraInfoError::Syntax {
            path: self.path.to_path_buf(),
            line,
            reason,
        }
    }

    /// A block mapping whose keys sit at exactly `indent`.
    fn block_map(&mut self, indent: usize) -> Result<Node, CameraInfoError> {
        let mut entries: Vec<(String, Node)> = Vec::new();
        while let Some(line) = self.lines.get(self.next) {
            if line.indent < indent {
                break;
            }
            let (number, content) = (line.number, line.content);
            if line.indent > indent {
                return Err(self.syntax(number, "unexpected indentation".into()));
            }
            if content.starts_with("- ") || content == "-" {
                return Err(self.syntax(number, "expected `key: value`, found a list item".into()));
            }
            let Some((key, rest)) = split_key(content) else {
                return Err(
                    self.syntax(number, format!("expected `key: value`, found `{content}`"))
                );
            };
            let key = unquote(key, number, self)?.0;
            if entries.iter().any(|(k, _)| *k == key) {
                return Err(self.syntax(number, format!("duplicate key `{key}`")));
            }
            self.next += 1;
            let value = if rest.is_empty() {
                match self.lines.get(self.next) {
                    Some(l) if l.indent >= indent && l.content.starts_with('-') => {
                        let seq_indent = l.indent;
                        self.block_seq(seq_indent)?
                    }
                    Some(l) if l.indent > indent => {
                        let child = l.indent;
                        self.block_map(child)?
                    }
                    _ => Node::Scalar {
                        text: String::new(),
                        quoted: false,
                    },
                }
            } else {
                self.inline_value(rest, number)?
            };
            entries.push((key, value));
        }
        Ok(Node::Map(entries))
    }

    /// A block sequence (`- item` lines at `indent`) of scalars or flow values.
    fn block_seq(&mut self, indent: usize) -> Result<Node, CameraInfoError> {
        let mut items = Vec::new();
        while let Some(line) = self.lines.get(self.next) {
            if line.indent != indent || !(line.content.starts_with("- ") || line.content == "-") {
                break;
            }
            let (number, rest) = (line.number, line.content[1..].trim_start());
            self.next += 1;
            items.push(self.inline_value(rest, number)?);
        }
        Ok(Node::Seq(items))
    }

    /// A value on the rest of a line: a flow collection (which may continue on later lines) or a
    /// scalar.
    fn inline_value(&mut self, rest: &str, number: usize) -> Result<Node, CameraInfoError> {
        if rest.starts_with('[') || rest.starts_with('{') {
            let mut text = rest.to_string();
            while !balanced(&text) {
                let Some(line) = self.lines.get(self.next) else {
                    return Err(self.syntax(number, "unclosed `[` or `{`".into()));
                };
                text.push(' ');
                text.push_str(line.content);
                self.next += 1;
            }
            let mut flow = Flow {
                chars: text.chars().collect(),
                pos: 0,
            };
            let node = flow.value(false).map_err(|r| self.syntax(number, r))?;
            flow.skip_ws();
            if flow.pos != flow.chars.len() {
                return Err(self.syntax(number, "unexpected text after the closing bracket".into()));
            }
            Ok(node)
        } else {
            let (text, quoted) = unquote(rest, number, self)?;
            Ok(Node::Scalar { text, quoted })
        }
    }
}

/// Splits `key: value` at the first `:` followed by a space or the end of the line, outside quotes.
fn split_key(content: &str) -> Option<(&str, &str)> {
    let mut quote: Option<char> = None;
    let bytes: Vec<(usize, char)> = content.char_indices().collect();
    for (n, &(i, c)) in bytes.iter().enumerate() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if (c == '"' || c == '\'') && n == 0 => quote = Some(c),
            None if c == ':' => {
                let next = bytes.get(n + 1).map(|&(_, c)| c);
                if next.is_none_or(char::is_whitespace) {
                    let key = content[..i].trim();
                    if key.is_empty() {
                        return None;
                    }
                    return Some((key, content[i + 1..].trim()));
                }
            }
            None => {}
        }
    }
    None
}

/// Whether every `[`/`{` outside quotes is closed.
fn balanced(text: &str) -> bool {
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    for c in text.chars() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                '"' | '\'' => quote = Some(c),
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                _ => {}
            },
        }
    }
    depth <= 0 && quote.is_none()
}

/// A scalar on its own: strips matching quotes (with `\"`, `\\`, `\n`, `\t` escapes in double
/// quotes and `''` in single quotes). Returns the text and whether it was quoted.
fn unquote(s: &str, number: usize, p: &Parser<'_>) -> Result<(String, bool), CameraInfoError> {
    let mut flow = Flow {
        chars: s.chars().collect(),
        pos: 0,
    };
    match s.chars().next() {
        Some('"' | '\'') => {
            let text = flow.quoted().map_err(|r| p.syntax(number, r))?;
            flow.skip_ws();
            if flow.pos != flow.chars.len() {
                return Err(p.syntax(number, "unexpected text after a quoted string".into()));
            }
            Ok((text, true))
        }
        _ => Ok((s.trim().to_string(), false)),
    }
}

/// Parser of flow collections: `[a, b]`, `{k: v, ...}`, nested.
struct Flow {
    chars: Vec<char>,
    pos: usize,
}

impl Flow {
    fn skip_ws(&mut self) {
        while self.chars.get(self.pos).is_some_and(|c| c.is_whitespace()) {
            self.pos += 1;
        }
    }

    fn peek(&self) -> Option<char> {
        self.chars.get(self.pos).copied()
    }

    fn expect(&mut self, want: char) -> Result<(), String> {
        self.skip_ws();
        match self.peek() {
            Some(c) if c == want => {
                self.pos += 1;
                Ok(())
            }
            Some(c) => Err(format!("expected `{want}`, found `{c}`")),
            None => Err(format!("expected `{want}`, found the end")),
        }
    }

    /// A value; `is_key` stops plain scalars at `:` too.
    fn value(&mut self, is_key: bool) -> Result<Node, String> {
        self.skip_ws();
        match self.peek() {
            Some('[') => {
                self.pos += 1;
                let mut items = Vec::new();
                loop {
                    self.skip_ws();
                    if self.peek() == Some(']') {
                        self.pos += 1;
                        return Ok(Node::Seq(items));
                    }
                    items.push(self.value(false)?);
                    self.skip_ws();
                    match self.peek() {
                        Some(',') => self.pos += 1,
                        Some(']') => {}
                        _ => return Err("expected `,` or `]` in a list".into()),
                    }
                }
            }
            Some('{') => {
                self.pos += 1;
                let mut entries: Vec<(String, Node)> = Vec::new();
                loop {
                    self.skip_ws();
                    if self.peek() == Some('}') {
                        self.pos += 1;
                        return Ok(Node::Map(entries));
                    }
                    let key = match self.value(true)? {
                        Node::Scalar { text, .. } => text,
                        _ => return Err("a mapping key must be a scalar".into()),
                    };
                    if entries.iter().any(|(k, _)| *k == key) {
                        return Err(format!("duplicate key `{key}`"));
                    }
                    self.expect(':')?;
                    let v = self.value(false)?;
                    entries.push((key, v));
                    self.skip_ws();
                    match self.peek() {
                        Some(',') => self.pos += 1,
                        Some('}') => {}
                        _ => return Err("expected `,` or `}` in a mapping".into()),
                    }
                }
            }
            Some('"' | '\'') => Ok(Node::Scalar {
                text: self.quoted()?,
                quoted: true,
            }),
            Some(_) => {
                let start = self.pos;
                while let Some(c) = self.peek() {
                    if matches!(c, ',' | ']' | '}' | '[' | '{') || (is_key && c == ':') {
                        break;
                    }
                    self.pos += 1;
                }
                let text: String = self.chars[start..self.pos].iter().collect();
                Ok(Node::Scalar {
                    text: text.trim().to_string(),
                    quoted: false,
                })
            }
            None => Err("expected a value, found the end".into()),
        }
    }

    fn quoted(&mut self) -> Result<String, String> {
        let Some(q) = self.peek() else {
            return Err("expected a quoted string".into());
        };
        self.pos += 1;
        let mut out = String::new();
        loop {
            let Some(c) = self.peek() else {
                return Err("unclosed quoted string".into());
            };
            self.pos += 1;
            match (q, c) {
                ('\'', '\'') if self.peek() == Some('\'') => {
                    self.pos += 1;
                    out.push('\'');
                }
                (_, c) if c == q => return Ok(out),
                ('"', '\\') => {
                    let e = self.peek().ok_or("unclosed quoted string")?;
                    self.pos += 1;
                    out.push(match e {
                        'n' => '\n',
                        't' => '\t',
                        '"' | '\\' | '/' => e,
                        _ => return Err(format!("unsupported escape `\\{e}`")),
                    });
                }
                (_, c) => out.push(c),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CameraInfo, CameraInfoError> {
        CameraInfo::from_yaml_str(text, Path::new("cam.yaml"))
    }

    const ROS: &str = "\
# written by camera_calibration
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [525.0, 0.000000, 319.5, 0, 525.5, 239.5,
         0, 0, 1]   # wrapped
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix: {rows: 3, cols: 4, data: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]}
unknown_key: {a: [1, {b: 2}]}
";

    #[test]
    fn reads_ros_file() {
        let info = parse(ROS).unwrap();
        assert_eq!((info.width, info.height), (640, 480));
        assert_eq!(info.camera.intrinsics(), [525.0, 525.5, 319.5, 239.5]);
        assert_eq!(info.camera_name.as_deref(), Some("narrow_stereo"));
        assert_eq!(info.distortion_model.as_deref(), Some("plumb_bob"));
        assert_eq!(info.distortion_coefficients, vec![0.1, -0.2, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn flow_and_block_forms() {
        let info = parse(
            "image_width: 4\nimage_height: '3'\ncamera_matrix: {rows: 3, cols: 3, data: [2, 0, 1, 0, 2, 1, 0, 0, 1]}\n",
        )
        .unwrap();
        assert_eq!(info.camera.intrinsics(), [2.0, 2.0, 1.0, 1.0]);
        assert_eq!(info.camera_name, None);
        assert!(info.distortion_coefficients.is_empty());
        let block = "image_width: 4\nimage_height: 3\ncamera_name: \"my \\\"cam\\\"\"\ncamera_matrix:\n  data:\n  - 2\n  - 0\n  - 1\n  - 0\n  - 2\n  - 1\n  - 0\n  - 0\n  - 1\n";
        let info = parse(block).unwrap();
        assert_eq!(info.camera_name.as_deref(), Some("my \"cam\""));
    }

    #[test]
    fn yaml_string_round_trips() {
        for s in ["cam", "a b", "null", "-x", "q\"uote\\", "t#x", "1.5", ""] {
            let yaml = format!("k: {}\n", yaml_string(s));
            let root = parse_yaml(&yaml, Path::new("x")).unwrap();
            assert_eq!(root.get("k").and_then(Node::scalar), Some(s), "{yaml}");
        }
    }

    #[test]
    fn syntax_errors_name_the_line() {
        for (text, line) in [
            ("image_width 640\n", 1),
            ("a: 1\n  b: 2\n", 2),
            ("a: [1, 2\n", 1),
            ("a: 1\na: 2\n", 2),
            ("a: \"open\n", 1),
        ] {
            match parse(text) {
                Err(CameraInfoError::Syntax { line: l, .. }) => assert_eq!(l, line, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn value_errors_name_the_key() {
        let base = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [525, 0, 320, 0, 525, 240, 0, 0, 1]\n";
        let cases = [
            (base.replace("640", "0"), "image_width"),
            (base.replace("480", "-1"), "image_height"),
            (base.replace("cols: 3", "cols: 4"), "camera_matrix.cols"),
            (base.replace(", 0, 0, 1]", ", 0, 1]"), "camera_matrix.data"),
            (base.replace("[525, 0,", "[525, 0.5,"), "camera_matrix.data"),
            (base.replace("[525,", "[abc,"), "camera_matrix.data"),
            (base.replace("[525,", "[-525,"), "camera_matrix.data"),
            (base.replace("320", ".inf"), "camera_matrix.data"),
            (
                base.to_string() + "distortion_coefficients: {data: [nan]}\n",
                "distortion_coefficients.data",
            ),
        ];
        for (text, key) in cases {
            match parse(&text) {
                Err(CameraInfoError::InvalidValue { key: k, .. }) => assert_eq!(k, key, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        match parse("image_width: 640\nimage_height: 480\n") {
            Err(CameraInfoError::MissingKey { key, .. }) => assert_eq!(key, "camera_matrix"),
            other => panic!("{other:?}"),
        }
        match parse("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3}\n") {
            Err(CameraInfoError::MissingKey { key, .. }) => assert_eq!(key, "camera_matrix.data"),
            other => panic!("{other:?}"),
        }
    }
}
