//! URDF as ROS tools read it, before urdf-rs's stricter deserialiser sees it.
//!
//! urdfdom (ROS) and yourdfpy take the first of an element that should appear once, ignore
//! what they do not use, and let `<limit>` leave out `velocity` and `effort`; urdf-rs refuses
//! all of these ("duplicate field `axis`", "missing field `velocity`"). This pass rewrites
//! the document into the form urdf-rs reads, with the meaning those tools give it:
//!
//! - in a `<joint>`, a `<visual>`, a `<collision>` or a `<link>`, the first of each element
//!   that may appear once is kept (`axis`, `limit`, `origin`, `geometry`, `inertial`, ...);
//! - a `<geometry>` keeps its first shape (`box`, `cylinder`, `sphere`, `capsule`, `mesh`);
//!   a visual or collision without one, or with a mesh that names no file, is dropped;
//! - `<limit>` without `velocity` or `effort` gets 0 (no limit);
//! - a `<texture>` that names no file is dropped;
//! - a vector with more numbers than it has components (`rpy="-3.14 1.57 0 0"`,
//!   `scale="1 1 1 1"`) keeps the leading ones, as yourdfpy does.
//!
//! The document is taken apart and written back with its raw (still escaped) text, so
//! nothing else changes. Its nesting depth is bounded before this runs.

use quick_xml::events::Event;

#[derive(Debug, Clone)]
enum Node {
    Element(Element),
    /// Text, an entity reference or a CDATA section, exactly as written.
    Raw(String),
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    attrs: Vec<(String, String)>,
    children: Vec<Node>,
}

impl Element {
    fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    fn elements(&self) -> impl Iterator<Item = &Element> {
        self.children.iter().filter_map(|n| match n {
            Node::Element(e) => Some(e),
            Node::Raw(_) => None,
        })
    }
}

fn start(e: &quick_xml::events::BytesStart<'_>) -> Option<Element> {
    let name = String::from_utf8(e.name().as_ref().to_vec()).ok()?;
    let mut attrs = Vec::new();
    for a in e.attributes().with_checks(false) {
        let a = a.ok()?;
        attrs.push((
            String::from_utf8(a.key.as_ref().to_vec()).ok()?,
            String::from_utf8(a.value.to_vec()).ok()?,
        ));
    }
    Some(Element {
        name,
        attrs,
        children: Vec::new(),
    })
}

/// The document's root element, or `None` when it does not parse (urdf-rs then says why).
fn parse(text: &str) -> Option<Element> {
    let mut reader = quick_xml::Reader::from_str(text);
    let mut stack: Vec<Element> = Vec::new();
    let mut root = None;
    let push =
        |stack: &mut Vec<Element>, root: &mut Option<Element>, node: Node| match stack.last_mut() {
            Some(parent) => parent.children.push(node),
            None => {
                if let Node::Element(e) = node {
                    *root = Some(e);
                }
            }
        };
    loop {
        match reader.read_event().ok()? {
            Event::Start(e) => stack.push(start(&e)?),
            Event::Empty(e) => push(&mut stack, &mut root, Node::Element(start(&e)?)),
            Event::End(_) => {
                let done = stack.pop()?;
                push(&mut stack, &mut root, Node::Element(done));
            }
            Event::Text(t) => {
                let raw = String::from_utf8(t.to_vec()).ok()?;
                if !raw.trim().is_empty() && !stack.is_empty() {
                    push(&mut stack, &mut root, Node::Raw(raw));
                }
            }
            Event::GeneralRef(r) => {
                let raw = format!("&{};", std::str::from_utf8(r.as_ref()).ok()?);
                push(&mut stack, &mut root, Node::Raw(raw));
            }
            Event::CData(c) => {
                let raw = format!("<![CDATA[{}]]>", std::str::from_utf8(c.as_ref()).ok()?);
                push(&mut stack, &mut root, Node::Raw(raw));
            }
            Event::Eof => break,
            Event::Comment(_) | Event::Decl(_) | Event::PI(_) | Event::DocType(_) => {}
        }
    }
    if stack.is_empty() { root } else { None }
}

fn write(e: &Element, out: &mut String) {
    out.push('<');
    out.push_str(&e.name);
    for (k, v) in &e.attrs {
        // Raw values keep their escapes; one written in single quotes may hold a `"`.
        let q = if v.contains('"') { '\'' } else { '"' };
        out.push(' ');
        out.push_str(k);
        out.push('=');
        out.push(q);
        out.push_str(v);
        out.push(q);
    }
    if e.children.is_empty() {
        out.push_str("/>");
        return;
    }
    out.push('>');
    for c in &e.children {
        match c {
            Node::Element(child) => write(child, out),
            Node::Raw(raw) => out.push_str(raw),
        }
    }
    out.push_str("</");
    out.push_str(&e.name);
    out.push('>');
}

/// Keeps the first child element of each of `once`.
fn first_of_each(e: &mut Element, once: &[&str]) {
    let mut seen: Vec<String> = Vec::new();
    e.children.retain(|n| match n {
        Node::Element(c) if once.contains(&c.name.as_str()) => {
            if seen.contains(&c.name) {
                false
            } else {
                seen.push(c.name.clone());
                true
            }
        }
        _ => true,
    });
}

/// Keeps the leading `n` numbers of a vector attribute that has more.
fn trim_vector(e: &mut Element, key: &str, n: usize) {
    for (k, v) in &mut e.attrs {
        if k == key {
            let parts: Vec<&str> = v.split_whitespace().collect();
            if parts.len() > n {
                *v = parts[..n].join(" ");
            }
        }
    }
}

const SHAPES: &[&str] = &["box", "cylinder", "sphere", "capsule", "mesh"];

/// A visual or collision the way urdfdom reads it; `None` when it has no usable shape.
fn body_part(mut part: Element) -> Option<Element> {
    first_of_each(&mut part, &["origin", "geometry", "material"]);
    for c in &mut part.children {
        let Node::Element(c) = c else { continue };
        match c.name.as_str() {
            "origin" => {
                trim_vector(c, "xyz", 3);
                trim_vector(c, "rpy", 3);
            }
            "geometry" => {
                let shape = c
                    .elements()
                    .find(|s| SHAPES.contains(&s.name.as_str()))
                    .cloned();
                c.children = shape.into_iter().map(Node::Element).collect();
            }
            "material" => material(c),
            _ => {}
        }
    }
    let geometry = part.elements().find(|c| c.name == "geometry")?;
    let shape = geometry.elements().next()?;
    if shape.name == "mesh" && shape.attr("filename").is_none_or(|f| f.trim().is_empty()) {
        return None;
    }
    let mut part = part;
    for c in &mut part.children {
        if let Node::Element(g) = c
            && g.name == "geometry"
        {
            for s in &mut g.children {
                if let Node::Element(s) = s {
                    trim_vector(s, "scale", 3);
                    trim_vector(s, "size", 3);
                }
            }
        }
    }
    Some(part)
}

fn material(m: &mut Element) {
    first_of_each(m, &["color", "texture"]);
    m.children.retain(|n| match n {
        Node::Element(t) if t.name == "texture" => {
            t.attr("filename").is_some_and(|f| !f.trim().is_empty())
        }
        _ => true,
    });
    for c in &mut m.children {
        if let Node::Element(c) = c
            && c.name == "color"
        {
            trim_vector(c, "rgba", 4);
        }
    }
}

fn link(l: &mut Element) {
    first_of_each(l, &["inertial"]);
    let children = std::mem::take(&mut l.children);
    l.children = children
        .into_iter()
        .filter_map(|n| match n {
            Node::Element(c) if c.name == "visual" || c.name == "collision" => {
                body_part(c).map(Node::Element)
            }
            other => Some(other),
        })
        .collect();
}

fn joint(j: &mut Element) {
    first_of_each(
        j,
        &[
            "origin",
            "parent",
            "child",
            "axis",
            "calibration",
            "dynamics",
            "limit",
            "mimic",
            "safety_controller",
        ],
    );
    for c in &mut j.children {
        let Node::Element(c) = c else { continue };
        match c.name.as_str() {
            "origin" => {
                trim_vector(c, "xyz", 3);
                trim_vector(c, "rpy", 3);
            }
            "axis" => trim_vector(c, "xyz", 3),
            "limit" => {
                for key in ["velocity", "effort"] {
                    if c.attr(key).is_none() {
                        c.attrs.push((key.into(), "0".into()));
                    }
                }
            }
            _ => {}
        }
    }
}

/// The URDF rewritten as described in the module's documentation; the text unchanged when
/// it does not parse as XML (urdf-rs then names the error).
pub fn normalize(text: &str) -> std::borrow::Cow<'_, str> {
    let Some(mut robot) = parse(text) else {
        return text.into();
    };
    for c in &mut robot.children {
        let Node::Element(c) = c else { continue };
        match c.name.as_str() {
            "link" => link(c),
            "joint" => joint(c),
            "material" => material(c),
            _ => {}
        }
    }
    let mut out = String::with_capacity(text.len());
    out.push_str("<?xml version=\"1.0\"?>\n");
    write(&robot, &mut out);
    out.into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_ros_tools_accept_is_rewritten_for_urdf_rs() {
        let urdf = r#"<?xml version="1.0"?>
<!-- a comment -->
<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <material name="grey"><color rgba="0.5 0.5 0.5 1 1"/><texture/></material>
  <link name="a">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0 0"/>
      <geometry><mesh filename="m.obj" scale="1 1 1 1"/><material name="grey"/></geometry>
    </visual>
    <visual><geometry><mesh/></geometry></visual>
    <collision><geometry/></collision>
  </link>
  <link name="b"/>
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1"/>
  </joint>
  <gazebo reference="a"><material>Gazebo/Blue &amp; more</material></gazebo>
</robot>"#;
        let out = normalize(urdf);
        let robot = urdf_rs::read_from_string(&out).unwrap();
        assert_eq!(robot.links[0].visual.len(), 1);
        assert!(robot.links[0].collision.is_empty());
        assert_eq!(
            robot.joints[0].axis.xyz.0,
            [0.0, 0.0, 1.0],
            "the first axis"
        );
        assert_eq!(robot.joints[0].limit.velocity, 0.0);
        assert!(out.contains("Gazebo/Blue &amp; more"), "{out}");
        // Not XML: left for urdf-rs to name the error.
        assert_eq!(normalize("<robot"), "<robot");
    }
}
