//! Task descriptions read from an OWL ontology in RDF/XML (the format Protégé and KnowRob write).
//!
//! The paper stores the task knowledge in OWL files. We read the RDF/XML serialisation with a
//! small streaming XML reader (quick-xml) instead of a full OWL library: horned-owl 4 brings
//! ~35 k lines plus an RDF stack and a parser generator into every agent build, to extract a
//! dozen triples. The subset understood here is plain RDF/XML node elements
//! (`owl:NamedIndividual`, `rdf:Description`, or any typed node) with `rdf:about`/`rdf:ID`,
//! holding property elements that are either resources (`rdf:resource`) or literals:
//!
//! - a task individual lists `hasPositiveCapability` / `hasNegativeCapability` resources;
//! - each capability individual gives `capabilityName` (the name robot models use; default: its
//!   IRI fragment in lower case), `referenceMinimum`, `referenceMaximum` (the percent scale's
//!   range, required) and optionally `unit`.
//!
//! Property names are matched by local name, so any namespace prefix works. Anything else in the
//! file (classes, annotations, other individuals) is ignored. Errors name the source and line.

use std::collections::BTreeMap;
use std::fmt;

use quick_xml::events::{BytesStart, Event};
use quick_xml::reader::Reader;

use crate::capability::{CapabilitySpec, Polarity, TaskDescription};

/// The patrolling task description shipped with the crate (velocity and acceleration positive,
/// mass negative).
pub const PATROLLING_OWL: &str = include_str!("../data/patrolling.owl");

/// An ontology error: source name (file), line (1-based; 0 = whole file), message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OntologyError {
    pub source: String,
    pub line: usize,
    pub message: String,
}

impl fmt::Display for OntologyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.source, self.message)
        } else {
            write!(f, "{}:{}: {}", self.source, self.line, self.message)
        }
    }
}

impl std::error::Error for OntologyError {}

/// A property value: a resource (IRI fragment) or a literal.
#[derive(Clone, Debug)]
enum Value {
    Resource(String),
    Literal(String),
}

#[derive(Default, Debug)]
struct Individual {
    line: usize,
    properties: Vec<(String, Value, usize)>,
}

fn fragment(iri: &str) -> &str {
    iri.rsplit(['#', '/']).next().unwrap_or(iri)
}

fn local(name: &[u8]) -> String {
    let s = String::from_utf8_lossy(name);
    s.rsplit(':').next().unwrap_or(&s).to_string()
}

fn attr(e: &BytesStart<'_>, local_name: &str) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| local(a.key.as_ref()) == local_name)
        .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
}

/// Parse `text` (RDF/XML) and return the description of the task named `task` (the IRI
/// fragment of the task individual, e.g. "Patrolling"). `source` names the file in errors.
pub fn parse_task(text: &str, source: &str, task: &str) -> Result<TaskDescription, OntologyError> {
    let individuals = parse_individuals(text, source)?;
    let err = |line: usize, message: String| OntologyError { source: source.to_string(), line, message };
    let Some(t) = individuals.get(task) else {
        let tasks: Vec<&str> = individuals
            .iter()
            .filter(|(_, i)| {
                i.properties.iter().any(|(p, ..)| p.starts_with("has") && p.ends_with("Capability"))
            })
            .map(|(k, _)| k.as_str())
            .collect();
        return Err(err(0, format!("no task individual '{task}' (tasks found: {})", tasks.join(", "))));
    };
    let mut capabilities = Vec::new();
    for (prop, value, line) in &t.properties {
        let polarity = match prop.as_str() {
            "hasPositiveCapability" => Polarity::Positive,
            "hasNegativeCapability" => Polarity::Negative,
            _ => continue,
        };
        let Value::Resource(cap) = value else {
            return Err(err(*line, format!("{prop} must name a capability with rdf:resource")));
        };
        let Some(c) = individuals.get(cap) else {
            return Err(err(*line, format!("{prop} names '{cap}', which the ontology does not describe")));
        };
        let literal = |name: &str| {
            c.properties.iter().find_map(|(p, v, l)| match v {
                Value::Literal(s) if p == name => Some((s.trim().to_string(), *l)),
                _ => None,
            })
        };
        let number = |name: &str| -> Result<f64, OntologyError> {
            let (s, l) =
                literal(name).ok_or_else(|| err(c.line, format!("capability '{cap}' has no {name}")))?;
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(err(l, format!("capability '{cap}': {name} '{s}' is not a number"))),
            }
        };
        let (min, max) = (number("referenceMinimum")?, number("referenceMaximum")?);
        if max <= min {
            return Err(err(
                c.line,
                format!("capability '{cap}': referenceMaximum {max} must exceed referenceMinimum {min}"),
            ));
        }
        capabilities.push(CapabilitySpec {
            name: literal("capabilityName").map_or_else(|| cap.to_lowercase(), |(s, _)| s),
            polarity,
            min,
            max,
            unit: literal("unit").map(|(s, _)| s).unwrap_or_default(),
        });
    }
    if capabilities.is_empty() {
        return Err(err(
            t.line,
            format!("task '{task}' lists no hasPositiveCapability or hasNegativeCapability"),
        ));
    }
    Ok(TaskDescription { task: task.to_string(), capabilities })
}

fn parse_individuals(text: &str, source: &str) -> Result<BTreeMap<String, Individual>, OntologyError> {
    let line_at = |pos: u64| {
        text.as_bytes()[..(pos as usize).min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
    };
    let mut reader = Reader::from_str(text);
    let mut out: BTreeMap<String, Individual> = BTreeMap::new();
    // depth 1 = rdf:RDF, 2 = node elements, 3 = property elements.
    let mut depth = 0usize;
    let mut subject: Option<String> = None;
    let mut property: Option<(String, String, usize)> = None;
    let mut saw_root = false;
    loop {
        let pos = reader.buffer_position();
        let event = reader.read_event().map_err(|e| OntologyError {
            source: source.to_string(),
            line: line_at(reader.error_position()),
            message: format!("malformed XML: {e}"),
        })?;
        match event {
            Event::Start(e) | Event::Empty(e) if depth == 0 => {
                saw_root = true;
                if local(e.name().as_ref()) != "RDF" {
                    return Err(OntologyError {
                        source: source.to_string(),
                        line: line_at(pos),
                        message: "not an RDF/XML OWL file: the root element must be rdf:RDF".into(),
                    });
                }
                if matches!(reader_event_kind(&reader, text, pos), Kind::Start) {
                    depth = 1;
                }
            }
            Event::Start(e) => {
                depth += 1;
                if depth == 2 {
                    subject = attr(&e, "about").or_else(|| attr(&e, "ID")).map(|s| fragment(&s).to_string());
                    if let Some(s) = &subject {
                        out.entry(s.clone()).or_default().line = line_at(pos);
                    }
                } else if depth == 3 {
                    property = Some((local(e.name().as_ref()), String::new(), line_at(pos)));
                }
            }
            Event::Empty(e) => {
                if depth == 1 {
                    if let Some(s) = attr(&e, "about").or_else(|| attr(&e, "ID")) {
                        out.entry(fragment(&s).to_string()).or_default().line = line_at(pos);
                    }
                } else if depth == 2
                    && let (Some(s), Some(r)) = (&subject, attr(&e, "resource"))
                {
                    let ind = out.entry(s.clone()).or_default();
                    ind.properties.push((
                        local(e.name().as_ref()),
                        Value::Resource(fragment(&r).to_string()),
                        line_at(pos),
                    ));
                }
            }
            Event::Text(t) => {
                if let Some((_, buf, _)) = &mut property {
                    buf.push_str(&t.xml_content().unwrap_or_default());
                }
            }
            Event::CData(t) => {
                if let Some((_, buf, _)) = &mut property {
                    buf.push_str(&String::from_utf8_lossy(&t));
                }
            }
            Event::End(_) => {
                if depth == 3
                    && let (Some(s), Some((name, value, line))) = (&subject, property.take())
                {
                    out.entry(s.clone()).or_default().properties.push((name, Value::Literal(value), line));
                }
                if depth == 2 {
                    subject = None;
                }
                depth = depth.saturating_sub(1);
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if !saw_root {
        return Err(OntologyError {
            source: source.to_string(),
            line: 0,
            message: "empty ontology file".into(),
        });
    }
    Ok(out)
}

enum Kind {
    Start,
    Empty,
}

/// Whether the root element read at byte `pos` was `<rdf:RDF ...>` or `<rdf:RDF .../>`.
fn reader_event_kind(reader: &Reader<&[u8]>, text: &str, pos: u64) -> Kind {
    let end = (reader.buffer_position() as usize).min(text.len());
    if text[pos as usize..end].trim_end().ends_with("/>") { Kind::Empty } else { Kind::Start }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_patrolling_task_parses() {
        let t = parse_task(PATROLLING_OWL, "patrolling.owl", "Patrolling").unwrap();
        let names: Vec<_> = t.capabilities.iter().map(|c| (c.name.as_str(), c.polarity)).collect();
        assert_eq!(
            names,
            vec![
                ("velocity", Polarity::Positive),
                ("acceleration", Polarity::Positive),
                ("mass", Polarity::Negative)
            ]
        );
        assert_eq!(t.capabilities[0].unit, "m/s");
        assert!(t.capabilities.iter().all(|c| c.max > c.min));
    }

    #[test]
    fn errors_name_source_and_line() {
        let e = parse_task(PATROLLING_OWL, "p.owl", "Cleaning").unwrap_err();
        assert!(e.to_string().contains("no task individual 'Cleaning'"), "{e}");
        assert!(e.message.contains("Patrolling"), "{e}");
        let bad = PATROLLING_OWL.replacen(
            "<pb:referenceMaximum rdf:datatype=\"http://www.w3.org/2001/XMLSchema#double\">1.0",
            "<pb:referenceMaximum>fast",
            1,
        );
        let e = parse_task(&bad, "p.owl", "Patrolling").unwrap_err();
        assert!(e.message.contains("'fast' is not a number"), "{e}");
        assert!(e.line > 1, "{e}");
        let e = parse_task("<rdf:RDF><a></b></rdf:RDF>", "x.owl", "T").unwrap_err();
        assert!(e.message.contains("malformed XML"), "{e}");
        let e = parse_task("<html/>", "x.owl", "T").unwrap_err();
        assert!(e.message.contains("rdf:RDF"), "{e}");
        assert!(parse_task("", "x.owl", "T").is_err());
    }
}
