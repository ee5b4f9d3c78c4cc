//! Mitsuba 3's scene XML read into a tree of [`Object`]s: `<default>` and `$name` parameters,
//! `<include>`, `id` and `<ref>`, nested `<transform>`s, and the typed properties (`float`,
//! `integer`, `boolean`, `string`, `rgb`, `spectrum`, `point`, `vector`). Every error names the
//! file and the line. A file of an older version (below 2.0) has its parameter names upgraded
//! as Mitsuba does (`toWorld` → `to_world`).
//!
//! Reading a property marks it used; what nobody read is reported by [`Object::unused`], so a
//! parameter that tessera does not model is named in a warning instead of being dropped silently.

use std::cell::Cell;
use std::collections::HashMap;
use std::fmt;
use std::rc::Rc;

use glam::{DMat4, DVec3};

use crate::error::SceneError;

/// Where something was written: a file of the bundle and a line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Place {
    pub file: Rc<str>,
    pub line: usize,
}

impl Place {
    pub fn error(&self, message: impl Into<String>) -> SceneError {
        SceneError::at(self.file.as_ref(), self.line, message)
    }
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file, self.line)
    }
}

/// A property's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Float(f64),
    Integer(i64),
    Boolean(bool),
    Str(String),
    /// `rgb`.
    Color([f64; 3]),
    /// A `spectrum` given as one constant: grey on a reflectance; on an emitter, in Mitsuba's
    /// RGB mode, the sRGB of that constant times the CIE matching functions (not white).
    Uniform(f64),
    /// `point` or `vector`.
    Vector(DVec3),
    Transform(DMat4),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Value::Float(_) => "a float",
            Value::Integer(_) => "an integer",
            Value::Boolean(_) => "a boolean",
            Value::Str(_) => "a string",
            Value::Color(_) | Value::Uniform(_) => "a colour",
            Value::Vector(_) => "a point or vector",
            Value::Transform(_) => "a transform",
        }
    }
}

#[derive(Debug)]
pub struct Prop {
    pub value: Value,
    pub at: Place,
    used: Cell<bool>,
}

/// A plugin instance: `<shape type="obj">`, `<bsdf type="diffuse">`, …
#[derive(Debug)]
pub struct Object {
    /// The element: `scene`, `shape`, `bsdf`, `texture`, `emitter`, `sensor`, `film`,
    /// `rfilter`, `sampler`, `integrator`, `medium`, …
    pub tag: String,
    /// Its `type` attribute (empty for the scene).
    pub kind: String,
    pub id: Option<String>,
    pub at: Place,
    props: Vec<(String, Prop)>,
    /// Nested objects (and those a `<ref>` names), each with its `name` attribute if it has one.
    pub children: Vec<(Option<String>, Rc<Object>)>,
    /// Whether something interpreted this object (an unread one is reported).
    used: Cell<bool>,
}

/// A colour parameter: a constant, or a texture object.
#[derive(Clone, Debug)]
pub enum ColorParam {
    Constant([f64; 3]),
    Texture(Rc<Object>),
}

impl Object {
    pub fn mark_used(&self) {
        self.used.set(true);
    }

    pub fn is_used(&self) -> bool {
        self.used.get()
    }

    fn prop(&self, name: &str) -> Option<&Prop> {
        let p = self
            .props
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p)?;
        p.used.set(true);
        Some(p)
    }

    /// Where property `name` is written, or the object's own place.
    pub fn place_of(&self, name: &str) -> &Place {
        self.props
            .iter()
            .find(|(n, _)| n == name)
            .map_or(&self.at, |(_, p)| &p.at)
    }

    fn wrong(&self, name: &str, p: &Prop, wanted: &str) -> SceneError {
        p.at.error(format!(
            "{} `{name}` of {} must be {wanted}, not {}",
            self.tag,
            self.what(),
            p.value.kind()
        ))
    }

    /// `shape "obj"` or `bsdf "diffuse" (id "white")`, for messages.
    pub fn what(&self) -> String {
        match &self.id {
            Some(id) => format!("{} {:?} (id {id:?})", self.tag, self.kind),
            None => format!("{} {:?}", self.tag, self.kind),
        }
    }

    /// Whether property `name` is given; it counts as read (for parameters whose value changes
    /// only the noise, never the expected image).
    pub fn prop_is_given(&self, name: &str) -> bool {
        self.prop(name).is_some()
    }

    /// Whether property `name` is given as a string (it is not read).
    pub fn is_string(&self, name: &str) -> bool {
        self.props
            .iter()
            .any(|(n, p)| n == name && matches!(p.value, Value::Str(_)))
    }

    /// A float property (an integer is accepted), checked finite.
    pub fn float(&self, name: &str) -> Result<Option<f64>, SceneError> {
        let Some(p) = self.prop(name) else {
            return Ok(None);
        };
        let v = match p.value {
            Value::Float(v) => v,
            Value::Integer(i) => i as f64,
            _ => return Err(self.wrong(name, p, "a float")),
        };
        Ok(Some(v))
    }

    pub fn float_or(&self, name: &str, default: f64) -> Result<f64, SceneError> {
        Ok(self.float(name)?.unwrap_or(default))
    }

    pub fn integer(&self, name: &str) -> Result<Option<i64>, SceneError> {
        match self.prop(name) {
            None => Ok(None),
            Some(Prop {
                value: Value::Integer(i),
                ..
            }) => Ok(Some(*i)),
            Some(p) => Err(self.wrong(name, p, "an integer")),
        }
    }

    pub fn boolean_or(&self, name: &str, default: bool) -> Result<bool, SceneError> {
        match self.prop(name) {
            None => Ok(default),
            Some(Prop {
                value: Value::Boolean(b),
                ..
            }) => Ok(*b),
            Some(p) => Err(self.wrong(name, p, "a boolean")),
        }
    }

    pub fn string(&self, name: &str) -> Result<Option<&str>, SceneError> {
        match self.prop(name) {
            None => Ok(None),
            Some(Prop {
                value: Value::Str(s),
                ..
            }) => Ok(Some(s)),
            Some(p) => Err(self.wrong(name, p, "a string")),
        }
    }

    pub fn vector(&self, name: &str) -> Result<Option<DVec3>, SceneError> {
        match self.prop(name) {
            None => Ok(None),
            Some(Prop {
                value: Value::Vector(v),
                ..
            }) => Ok(Some(*v)),
            Some(p) => Err(self.wrong(name, p, "a point or vector")),
        }
    }

    pub fn transform(&self, name: &str) -> Result<Option<DMat4>, SceneError> {
        match self.prop(name) {
            None => Ok(None),
            Some(Prop {
                value: Value::Transform(m),
                ..
            }) => Ok(Some(*m)),
            Some(p) => Err(self.wrong(name, p, "a transform")),
        }
    }

    /// A colour property: `rgb`, a constant `spectrum`, a float (grey), or a nested or
    /// referenced texture of that name.
    pub fn color(&self, name: &str) -> Result<Option<ColorParam>, SceneError> {
        if let Some(t) = self.child(name) {
            return Ok(Some(ColorParam::Texture(t)));
        }
        match self.prop(name) {
            None => Ok(None),
            Some(p) => match p.value {
                Value::Color(c) => Ok(Some(ColorParam::Constant(c))),
                Value::Float(v) | Value::Uniform(v) => Ok(Some(ColorParam::Constant([v; 3]))),
                Value::Integer(i) => Ok(Some(ColorParam::Constant([i as f64; 3]))),
                _ => Err(self.wrong(name, p, "a colour (rgb, spectrum or float) or a texture")),
            },
        }
    }

    /// An emitted colour (`radiance`, `irradiance`, `intensity`): as [`Object::color`], but a
    /// constant `spectrum` is Mitsuba's RGB of a uniform spectrum,
    /// `v · xyz_to_srgb(1, 1, 1)` (src/core/properties.cpp, `get_texture_impl`).
    pub fn emitted_color(&self, name: &str) -> Result<Option<ColorParam>, SceneError> {
        if let Some(Prop {
            value: Value::Uniform(v),
            ..
        }) = self.prop(name)
        {
            return Ok(Some(ColorParam::Constant(
                UNIFORM_SPECTRUM_RGB.map(|c| c * v),
            )));
        }
        self.color(name)
    }

    /// The nested (or referenced) object named `name`.
    pub fn child(&self, name: &str) -> Option<Rc<Object>> {
        self.children
            .iter()
            .find(|(n, _)| n.as_deref() == Some(name))
            .map(|(_, o)| o.clone())
    }

    /// The nested objects of element `tag`, in order.
    pub fn children_of<'a>(&'a self, tag: &'a str) -> impl Iterator<Item = &'a Rc<Object>> + 'a {
        self.children
            .iter()
            .filter(move |(_, o)| o.tag == tag)
            .map(|(_, o)| o)
    }

    /// Properties no one has read: (name, place).
    pub fn unused(&self) -> impl Iterator<Item = (&str, &Place)> {
        self.props
            .iter()
            .filter(|(_, p)| !p.used.get())
            .map(|(n, p)| (n.as_str(), &p.at))
    }
}

/// The linear sRGB of a uniform spectrum of value 1 in Mitsuba's RGB mode (its CIE XYZ, the
/// matching functions' integrals, through the XYZ → sRGB matrix).
const UNIFORM_SPECTRUM_RGB: [f64; 3] = [1.204794, 0.948291, 0.908916];

/// What [`parse`] read: the scene object, and warnings.
pub struct Parsed {
    pub scene: Rc<Object>,
    pub warnings: Vec<String>,
}

/// Reads a file of the scene by its bundle path: its bytes, or an error naming who asked.
pub type ReadFile<'a> = dyn FnMut(&str, &Place) -> Result<Vec<u8>, SceneError> + 'a;

/// How deep `<include>`s may nest (a file including itself is refused before that).
const MAX_INCLUDE_DEPTH: usize = 16;

/// Parse the scene file `main` (a bundle path), with `defines` (`-D name=value`) overriding
/// its `<default>`s. `read` gives the bytes of an included file.
pub fn parse(
    main: &str,
    text: &str,
    defines: &[(String, String)],
    read: &mut ReadFile,
) -> Result<Parsed, SceneError> {
    let mut reader = Reader {
        params: defines.iter().cloned().collect(),
        ids: HashMap::new(),
        warnings: Vec::new(),
        read,
        stack: vec![main.to_string()],
        version_below_2: false,
        used_params: Default::default(),
    };
    let doc = roxmltree::Document::parse(text).map_err(|e| xml_error(main, &e))?;
    let root = doc.root_element();
    let file: Rc<str> = Rc::from(main);
    let at = Place {
        file: file.clone(),
        line: line_of(&doc, root),
    };
    if root.tag_name().name() != "scene" {
        return Err(at.error(format!(
            "the root element is <{}>; a Mitsuba scene file's is <scene version=\"3.0.0\">",
            root.tag_name().name()
        )));
    }
    reader.version(root, &at)?;
    let mut scene = Object {
        tag: "scene".into(),
        kind: String::new(),
        id: None,
        at,
        props: Vec::new(),
        children: Vec::new(),
        used: Cell::new(true),
    };
    reader.body(&doc, root, &file, &mut scene)?;
    for (name, _) in defines {
        if !reader.used_params.borrow().contains(name) {
            return Err(SceneError::new(
                main,
                format!(
                    "-D {name}: the scene has no parameter ${name} (no <default> and no use of it)"
                ),
            ));
        }
    }
    Ok(Parsed {
        scene: Rc::new(scene),
        warnings: reader.warnings,
    })
}

fn xml_error(file: &str, e: &roxmltree::Error) -> SceneError {
    let pos = e.pos();
    SceneError::at(file, pos.row as usize, format!("not well-formed XML: {e}"))
}

fn line_of(doc: &roxmltree::Document, node: roxmltree::Node) -> usize {
    doc.text_pos_at(node.range().start).row as usize
}

struct Reader<'r, 'a> {
    /// `-D` values first, then `<default>`s (a default never overrides).
    params: HashMap<String, String>,
    ids: HashMap<String, Rc<Object>>,
    warnings: Vec<String>,
    read: &'r mut ReadFile<'a>,
    /// The files being read, outermost first (an include cycle is refused).
    stack: Vec<String>,
    version_below_2: bool,
    /// Parameters substituted somewhere or given a `<default>`.
    used_params: std::cell::RefCell<std::collections::HashSet<String>>,
}

/// The elements that are plugin objects.
const OBJECT_TAGS: &[&str] = &[
    "shape",
    "bsdf",
    "texture",
    "emitter",
    "sensor",
    "film",
    "rfilter",
    "sampler",
    "integrator",
    "medium",
    "phase",
    "volume",
];

impl Reader<'_, '_> {
    fn version(&mut self, root: roxmltree::Node, at: &Place) -> Result<(), SceneError> {
        let Some(v) = root.attribute("version") else {
            return Err(at.error(
                "<scene> has no version attribute (Mitsuba 3 files say version=\"3.0.0\")",
            ));
        };
        let major: u32 = v
            .split('.')
            .next()
            .and_then(|m| m.trim().parse().ok())
            .ok_or_else(|| at.error(format!("<scene version={v:?}>: not a version number")))?;
        if major < 2 {
            self.version_below_2 = true;
        }
        Ok(())
    }

    /// An attribute with `$name` parameters substituted.
    fn attr(
        &self,
        node: roxmltree::Node,
        name: &str,
        at: &Place,
    ) -> Result<Option<String>, SceneError> {
        match node.attribute(name) {
            None => Ok(None),
            Some(raw) => self.substitute(raw, at).map(Some),
        }
    }

    /// Replace every `$name` by its parameter's value (the longest name that matches).
    fn substitute(&self, raw: &str, at: &Place) -> Result<String, SceneError> {
        if !raw.contains('$') {
            return Ok(raw.to_string());
        }
        let mut out = String::with_capacity(raw.len());
        let mut rest = raw;
        while let Some(i) = rest.find('$') {
            out.push_str(&rest[..i]);
            let after = &rest[i + 1..];
            let ident = after
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .unwrap_or(after.len());
            // The longest defined parameter that the identifier starts with.
            let key = (1..=ident)
                .rev()
                .map(|n| &after[..n])
                .find(|k| self.params.contains_key(*k));
            match key {
                Some(k) => {
                    self.used_params.borrow_mut().insert(k.to_string());
                    out.push_str(&self.params[k]);
                    rest = &after[k.len()..];
                }
                None if ident == 0 => {
                    out.push('$');
                    rest = after;
                }
                None => {
                    return Err(at.error(format!(
                        "${} is not defined: give it a <default name=\"{}\" value=\"…\"/> or -D {}=…",
                        &after[..ident],
                        &after[..ident],
                        &after[..ident]
                    )));
                }
            }
        }
        out.push_str(rest);
        Ok(out)
    }

    /// A required attribute.
    fn need(&self, node: roxmltree::Node, name: &str, at: &Place) -> Result<String, SceneError> {
        self.attr(node, name, at)?.ok_or_else(|| {
            at.error(format!(
                "<{}> needs a {name} attribute",
                node.tag_name().name()
            ))
        })
    }

    /// The `name` of a property, upgraded from camelCase for a file older than version 2.
    fn prop_name(&self, node: roxmltree::Node, at: &Place) -> Result<String, SceneError> {
        let name = self.need(node, "name", at)?;
        Ok(if self.version_below_2 {
            snake_case(&name)
        } else {
            name
        })
    }

    /// Read the children of `node` (in file `file`) into `into`.
    fn body(
        &mut self,
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        file: &Rc<str>,
        into: &mut Object,
    ) -> Result<(), SceneError> {
        for child in node.children().filter(roxmltree::Node::is_element) {
            let at = Place {
                file: file.clone(),
                line: line_of(doc, child),
            };
            let tag = child.tag_name().name();
            match tag {
                "default" => {
                    let name = self.need(child, "name", &at)?;
                    let value = self.need(child, "value", &at)?;
                    self.used_params.borrow_mut().insert(name.clone());
                    self.params.entry(name).or_insert(value);
                }
                "include" => {
                    let name = self.need(child, "filename", &at)?;
                    self.include(&name, &at, into)?;
                }
                "ref" => {
                    let id = self.need(child, "id", &at)?;
                    let object = self.ids.get(&id).cloned().ok_or_else(|| {
                        at.error(format!(
                            "<ref id={id:?}>: no object with that id before this line"
                        ))
                    })?;
                    let name = match child.attribute("name") {
                        Some(_) => Some(self.prop_name(child, &at)?),
                        None => None,
                    };
                    into.children.push((name, object));
                }
                "transform" => {
                    let name = self.prop_name(child, &at)?;
                    let m = self.transform(doc, child, file)?;
                    into.props.push((name, prop(Value::Transform(m), at)));
                }
                "alias" => {
                    let id = self.need(child, "id", &at)?;
                    let alias = self.need(child, "as", &at)?;
                    let object = self.ids.get(&id).cloned().ok_or_else(|| {
                        at.error(format!("<alias id={id:?}>: no object with that id"))
                    })?;
                    self.ids.insert(alias, object);
                }
                "path" => {
                    self.warnings.push(format!(
                        "{at}: <path> is not modelled: files are found relative to the scene file's folder"
                    ));
                }
                t if OBJECT_TAGS.contains(&t) => {
                    let object = self.object(doc, child, file, &at)?;
                    let name = match child.attribute("name") {
                        Some(_) => Some(self.prop_name(child, &at)?),
                        None => None,
                    };
                    into.children.push((name, object));
                }
                _ => {
                    let name = self.prop_name(child, &at)?;
                    let value = self.value(child, tag, &at)?;
                    into.props.push((name, prop(value, at)));
                }
            }
        }
        Ok(())
    }

    fn object(
        &mut self,
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        file: &Rc<str>,
        at: &Place,
    ) -> Result<Rc<Object>, SceneError> {
        let tag = node.tag_name().name();
        let kind = self.need(node, "type", at)?;
        let id = self.attr(node, "id", at)?;
        let mut object = Object {
            tag: tag.to_string(),
            kind,
            id: id.clone(),
            at: at.clone(),
            props: Vec::new(),
            children: Vec::new(),
            used: Cell::new(false),
        };
        self.body(doc, node, file, &mut object)?;
        let object = Rc::new(object);
        if let Some(id) = id {
            if self.ids.contains_key(&id) {
                return Err(at.error(format!("id {id:?} is given to a second object")));
            }
            self.ids.insert(id, object.clone());
        }
        Ok(object)
    }

    fn include(&mut self, name: &str, at: &Place, into: &mut Object) -> Result<(), SceneError> {
        // Relative to the including file's folder, as Mitsuba resolves it.
        let joined = crate::paths::join_relative(&at.file, name);
        let path = crate::paths::relative_path(&at.file, "<include> filename", &joined)
            .map_err(|e| at.error(e.message))?;
        if self.stack.contains(&path) {
            return Err(at.error(format!("<include filename={name:?}>: includes itself")));
        }
        if self.stack.len() > MAX_INCLUDE_DEPTH {
            return Err(at.error(format!(
                "<include>s nest more than {MAX_INCLUDE_DEPTH} deep"
            )));
        }
        let bytes = (self.read)(&path, at)?;
        let text = String::from_utf8(bytes)
            .map_err(|_| SceneError::new(&path, format!("not UTF-8 text (included at {at})")))?;
        let doc = roxmltree::Document::parse(&text).map_err(|e| xml_error(&path, &e))?;
        let root = doc.root_element();
        let file: Rc<str> = Rc::from(path.as_str());
        let root_at = Place {
            file: file.clone(),
            line: line_of(&doc, root),
        };
        if root.tag_name().name() != "scene" {
            return Err(root_at.error(format!(
                "an included file's root element must be <scene>, not <{}>",
                root.tag_name().name()
            )));
        }
        let below_2 = self.version_below_2;
        if root.attribute("version").is_some() {
            self.version(root, &root_at)?;
        }
        self.stack.push(path);
        let result = self.body(&doc, root, &file, into);
        self.stack.pop();
        self.version_below_2 = below_2;
        result
    }

    fn value(&self, node: roxmltree::Node, tag: &str, at: &Place) -> Result<Value, SceneError> {
        let value = || self.need(node, "value", at);
        Ok(match tag {
            "float" => Value::Float(number(&value()?, at)?),
            "integer" => {
                let v = value()?;
                Value::Integer(
                    v.trim()
                        .parse()
                        .map_err(|_| at.error(format!("<integer value={v:?}>: not an integer")))?,
                )
            }
            "boolean" => {
                let v = value()?;
                Value::Boolean(match v.trim().to_ascii_lowercase().as_str() {
                    "true" | "1" => true,
                    "false" | "0" => false,
                    _ => {
                        return Err(at.error(format!("<boolean value={v:?}>: not true or false")));
                    }
                })
            }
            "string" => Value::Str(value()?),
            "rgb" | "srgb" => Value::Color(rgb(&value()?, at)?),
            "spectrum" => match spectrum(&value()?, at)? {
                [r, g, b] if r == g && g == b => Value::Uniform(r),
                c => Value::Color(c),
            },
            "point" | "vector" => Value::Vector(self.point(node, at)?),
            _ => {
                return Err(at.error(format!(
                    "<{tag}> is not an element of Mitsuba 3's scene format"
                )));
            }
        })
    }

    /// A point or vector: `value="x y z"` or `x`, `y`, `z` attributes (each 0 if left out).
    fn point(&self, node: roxmltree::Node, at: &Place) -> Result<DVec3, SceneError> {
        if let Some(v) = self.attr(node, "value", at)? {
            let n = numbers(&v, at)?;
            return match n[..] {
                [s] => Ok(DVec3::splat(s)),
                [x, y, z] => Ok(DVec3::new(x, y, z)),
                _ => Err(at.error(format!("{v:?}: a point needs 3 numbers"))),
            };
        }
        self.xyz(node, at, 0.0)
    }

    fn xyz(&self, node: roxmltree::Node, at: &Place, default: f64) -> Result<DVec3, SceneError> {
        let mut c = [default; 3];
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            if let Some(v) = self.attr(node, axis, at)? {
                c[i] = number(&v, at)?;
            }
        }
        Ok(DVec3::from_array(c))
    }

    /// A `<transform>`: its operations applied in order, each after those before it.
    fn transform(
        &self,
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        file: &Rc<str>,
    ) -> Result<DMat4, SceneError> {
        let mut m = DMat4::IDENTITY;
        for op in node.children().filter(roxmltree::Node::is_element) {
            let at = Place {
                file: file.clone(),
                line: line_of(doc, op),
            };
            let step = match op.tag_name().name() {
                "translate" => DMat4::from_translation(self.vector_op(op, &at, 0.0)?),
                "scale" => DMat4::from_scale(self.vector_op(op, &at, 1.0)?),
                "rotate" => {
                    let axis = self.vector_op(op, &at, 0.0)?;
                    if !(axis.length() > 0.0) {
                        return Err(at.error("<rotate> needs a non-zero axis (x, y, z or value)"));
                    }
                    let angle = number(&self.need(op, "angle", &at)?, &at)?;
                    DMat4::from_axis_angle(axis.normalize(), angle.to_radians())
                }
                "matrix" => {
                    let v = self.need(op, "value", &at)?;
                    let n = numbers(&v, &at)?;
                    match n.len() {
                        16 => DMat4::from_cols_array(&n.try_into().expect("16")).transpose(),
                        9 => {
                            let r = |i: usize| {
                                glam::DVec4::new(n[3 * i], n[3 * i + 1], n[3 * i + 2], 0.0)
                            };
                            DMat4::from_cols(r(0), r(1), r(2), glam::DVec4::W).transpose()
                        }
                        k => {
                            return Err(at.error(format!(
                                "<matrix> needs 16 numbers (row by row) or 9, not {k}"
                            )));
                        }
                    }
                }
                "lookat" | "lookAt" => {
                    let get = |name: &str| -> Result<DVec3, SceneError> {
                        let v = self.need(op, name, &at)?;
                        let n = numbers(&v, &at)?;
                        match n[..] {
                            [x, y, z] => Ok(DVec3::new(x, y, z)),
                            _ => Err(at.error(format!("<lookat {name}={v:?}>: needs 3 numbers"))),
                        }
                    };
                    let origin = get("origin")?;
                    let target = get("target")?;
                    let up = match op.attribute("up") {
                        Some(_) => get("up")?,
                        None => DVec3::Y,
                    };
                    look_at(origin, target, up)
                        .map_err(|why| at.error(format!("<lookat>: {why}")))?
                }
                other => {
                    return Err(at.error(format!(
                        "<{other}> is not a transform operation (translate, rotate, scale, matrix, lookat)"
                    )));
                }
            };
            m = step * m;
        }
        if !m.is_finite() {
            return Err(SceneError::new(
                file.as_ref(),
                "a <transform> is not finite",
            ));
        }
        Ok(m)
    }

    /// `value="x y z"` (or one number for all three) or `x`, `y`, `z` attributes.
    fn vector_op(
        &self,
        node: roxmltree::Node,
        at: &Place,
        default: f64,
    ) -> Result<DVec3, SceneError> {
        match self.attr(node, "value", at)? {
            Some(v) => match numbers(&v, at)?[..] {
                [s] => Ok(DVec3::splat(s)),
                [x, y, z] => Ok(DVec3::new(x, y, z)),
                _ => Err(at.error(format!("value={v:?}: needs 1 or 3 numbers"))),
            },
            None => self.xyz(node, at, default),
        }
    }
}

fn prop(value: Value, at: Place) -> Prop {
    Prop {
        value,
        at,
        used: Cell::new(false),
    }
}

/// Mitsuba's `lookat`: local +z towards the target, +y the up direction made orthogonal, +x
/// their `up × dir` (to the image's left), at `origin`.
pub fn look_at(origin: DVec3, target: DVec3, up: DVec3) -> Result<DMat4, &'static str> {
    let dir = (target - origin).normalize_or_zero();
    if dir == DVec3::ZERO {
        return Err("target must differ from origin");
    }
    let left = up.cross(dir).normalize_or_zero();
    if left == DVec3::ZERO {
        return Err("up must not be parallel to the view direction");
    }
    let new_up = dir.cross(left);
    Ok(DMat4::from_cols(
        left.extend(0.0),
        new_up.extend(0.0),
        dir.extend(0.0),
        origin.extend(1.0),
    ))
}

/// `fovAxis` → `fov_axis`, `intIOR` → `int_ior`: Mitsuba's upgrade of older files' parameter
/// names (`camel_to_underscore_case`, src/core/parser.cpp): an underscore where a lower-case
/// letter meets an upper-case one, the upper-case run lowered.
fn snake_case(name: &str) -> String {
    let mut out = String::with_capacity(name.len() + 4);
    let mut previous_lower = false;
    for c in name.chars() {
        if c.is_ascii_uppercase() {
            if previous_lower {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
            previous_lower = false;
        } else {
            out.push(c);
            previous_lower = c.is_ascii_lowercase();
        }
    }
    out
}

fn number(s: &str, at: &Place) -> Result<f64, SceneError> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(at.error(format!("{s:?} is not a finite number"))),
    }
}

/// Numbers separated by commas and/or white space.
fn numbers(s: &str, at: &Place) -> Result<Vec<f64>, SceneError> {
    s.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|w| !w.is_empty())
        .map(|w| number(w, at))
        .collect()
}

fn rgb(s: &str, at: &Place) -> Result<[f64; 3], SceneError> {
    match numbers(s, at)?[..] {
        [v] => Ok([v; 3]),
        [r, g, b] => Ok([r, g, b]),
        _ => Err(at.error(format!("<rgb value={s:?}>: needs 3 numbers (or 1)"))),
    }
}

/// A `spectrum` given as one constant (or as `wavelength:value` pairs that are all equal).
fn spectrum(s: &str, at: &Place) -> Result<[f64; 3], SceneError> {
    if !s.contains(':') {
        return match numbers(s, at)?[..] {
            [v] => Ok([v; 3]),
            _ => Err(at.error(format!(
                "<spectrum value={s:?}>: tessera reads a spectrum given as one constant (use <rgb> for a colour)"
            ))),
        };
    }
    let mut values = Vec::new();
    for pair in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (_, v) = pair
            .split_once(':')
            .ok_or_else(|| at.error(format!("{pair:?}: not wavelength:value")))?;
        values.push(number(v, at)?);
    }
    match values.first() {
        Some(&v) if values.iter().all(|&x| x == v) => Ok([v; 3]),
        _ => Err(at.error(
            "<spectrum>: a spectrum that varies with wavelength is not modelled (tessera renders RGB: give an <rgb>)",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_none(path: &str, at: &Place) -> Result<Vec<u8>, SceneError> {
        Err(at.error(format!("{path}: no such file")))
    }

    fn parse_str(text: &str, defines: &[(&str, &str)]) -> Result<Parsed, SceneError> {
        let d: Vec<(String, String)> = defines
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        parse("s.xml", text, &d, &mut read_none)
    }

    #[test]
    fn defaults_are_substituted_and_overridden_by_defines() {
        let text = r#"<scene version="3.0.0">
            <default name="spp" value="16"/>
            <default name="res" value="64"/>
            <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
            <film type="hdrfilm"><integer name="width" value="$res"/><string name="s" value="a$res$resb"/></film>
        </scene>"#;
        let p = parse_str(text, &[("spp", "4")]).unwrap();
        let sampler = p.scene.children_of("sampler").next().unwrap();
        assert_eq!(sampler.integer("sample_count").unwrap(), Some(4));
        let film = p.scene.children_of("film").next().unwrap();
        assert_eq!(film.integer("width").unwrap(), Some(64));
        assert_eq!(film.string("s").unwrap(), Some("a6464b"));
        let e = parse_str(
            r#"<scene version="3.0.0"><float name="x" value="$nope"/></scene>"#,
            &[],
        )
        .err()
        .unwrap();
        assert_eq!(e.line, Some(1));
        assert!(e.message.contains("$nope is not defined"), "{e}");
    }

    #[test]
    fn refs_share_objects_and_unknown_ids_are_errors() {
        let text = r#"<scene version="3.0.0">
            <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.8, 0.8, 0.8"/></bsdf>
            <shape type="cube"><ref id="white"/></shape>
            <shape type="cube"><ref id="nope"/></shape>
        </scene>"#;
        let e = parse_str(text, &[]).err().unwrap();
        assert_eq!(e.line, Some(4), "{e}");
        let ok = text.replace(r#"<shape type="cube"><ref id="nope"/></shape>"#, "");
        let p = parse_str(&ok, &[]).unwrap();
        let shape = p.scene.children_of("shape").next().unwrap();
        let bsdf = shape.children_of("bsdf").next().unwrap();
        assert!(Rc::ptr_eq(
            bsdf,
            p.scene.children_of("bsdf").next().unwrap()
        ));
        match bsdf.color("reflectance").unwrap() {
            Some(ColorParam::Constant(c)) => assert_eq!(c, [0.8; 3]),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn transform_operations_compose_in_order() {
        let text = r#"<scene version="3.0.0"><shape type="cube"><transform name="to_world">
            <scale value="2"/><rotate y="1" angle="90"/><translate x="1" y="2" z="3"/>
        </transform></shape></scene>"#;
        let p = parse_str(text, &[]).unwrap();
        let shape = p.scene.children_of("shape").next().unwrap();
        let m = shape.transform("to_world").unwrap().unwrap();
        // (1, 0, 0) scaled to (2, 0, 0), rotated 90° about +y to (0, 0, −2), translated.
        let p1 = m.transform_point3(DVec3::X);
        assert!((p1 - DVec3::new(1.0, 2.0, 1.0)).length() < 1e-12, "{p1}");
        let m = parse_str(
            r#"<scene version="3.0.0"><shape type="cube"><transform name="to_world"><matrix value="1 0 0 5  0 1 0 6  0 0 1 7  0 0 0 1"/></transform></shape></scene>"#,
            &[],
        )
        .unwrap();
        let shape = m.scene.children_of("shape").next().unwrap();
        let t = shape.transform("to_world").unwrap().unwrap();
        assert_eq!(t.transform_point3(DVec3::ZERO), DVec3::new(5.0, 6.0, 7.0));
    }

    #[test]
    fn look_at_puts_local_z_towards_the_target_and_x_to_the_left() {
        let m = look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, 5.0), DVec3::Y).unwrap();
        assert_eq!(m.transform_vector3(DVec3::Z), DVec3::Z);
        // up × dir = y × z = +x.
        assert_eq!(m.transform_vector3(DVec3::X), DVec3::X);
        assert!(look_at(DVec3::ZERO, DVec3::Y, DVec3::Y).is_err());
    }

    #[test]
    fn includes_are_read_relative_to_the_scene_and_cycles_refused() {
        let mut files: HashMap<String, String> = HashMap::new();
        files.insert(
            "parts/bsdfs.xml".into(),
            r#"<scene version="3.0.0"><bsdf type="diffuse" id="grey"/></scene>"#.into(),
        );
        files.insert(
            "loop.xml".into(),
            r#"<scene version="3.0.0"><include filename="loop.xml"/></scene>"#.into(),
        );
        let mut read = |path: &str, at: &Place| -> Result<Vec<u8>, SceneError> {
            files
                .get(path)
                .map(|s| s.clone().into_bytes())
                .ok_or_else(|| at.error(format!("{path} is missing")))
        };
        let text = r#"<scene version="3.0.0"><include filename="parts/bsdfs.xml"/><shape type="cube"><ref id="grey"/></shape></scene>"#;
        let p = parse("s.xml", text, &[], &mut read).unwrap();
        assert!(
            p.scene
                .children_of("shape")
                .next()
                .unwrap()
                .child("grey")
                .is_none()
        );
        let text = r#"<scene version="3.0.0"><include filename="loop.xml"/></scene>"#;
        let e = parse("s.xml", text, &[], &mut read).err().unwrap();
        assert!(e.message.contains("includes itself"), "{e}");
        let text = r#"<scene version="3.0.0"><include filename="../../up.xml"/></scene>"#;
        assert!(parse("s.xml", text, &[], &mut read).is_err());
    }

    #[test]
    fn old_versions_have_their_names_upgraded_and_bad_input_names_the_line() {
        let text = "<scene version=\"0.5.0\">\n<sensor type=\"perspective\">\n<float name=\"fovAxis\" value=\"1\"/></sensor></scene>";
        let p = parse_str(text, &[]).unwrap();
        let sensor = p.scene.children_of("sensor").next().unwrap();
        assert_eq!(sensor.float("fov_axis").unwrap(), Some(1.0));
        assert_eq!(snake_case("intIOR"), "int_ior");
        assert_eq!(snake_case("toWorld"), "to_world");
        assert_eq!(snake_case("specularReflectance"), "specular_reflectance");
        let bad = "<scene version=\"3.0.0\">\n<float name=\"x\" value=\"abc\"/>\n</scene>";
        assert_eq!(parse_str(bad, &[]).err().unwrap().line, Some(2));
        let broken = "<scene version=\"3.0.0\">\n<shape type=\"cube\">\n</scene>";
        let e = parse_str(broken, &[]).err().unwrap();
        assert!(e.message.contains("XML"), "{e}");
        assert_eq!(e.line, Some(3));
        let wrong = r#"<scene version="3.0.0"><float name="x" value="1"/></scene>"#;
        let p = parse_str(wrong, &[]).unwrap();
        assert!(p.scene.string("x").is_err());
        assert!(spectrum("400:0.5, 500:0.7", &p.scene.at).is_err());
        assert_eq!(spectrum("400:0.5, 500:0.5", &p.scene.at).unwrap(), [0.5; 3]);
    }
}
