//! Building footprints from an OpenStreetMap XML extract: `building=*` ways and multipolygon
//! relations.

use super::{FootprintError, MAX_OSM_XML_NODES, RawBuilding, refuse, ring_of};
use std::collections::HashMap;

/// Buildings from an OpenStreetMap XML extract (`.osm`): ways tagged `building=*` (not `no`)
/// and multipolygon relations tagged `building=*` (their outer ways, joined into rings where
/// a ring is split over several ways; inner ways are courtyards). `building:part` outlines are
/// not read. A way whose nodes the extract lacks is refused.
pub fn read_osm(text: &str) -> Result<Vec<RawBuilding>, FootprintError> {
    let options = roxmltree::ParsingOptions {
        nodes_limit: MAX_OSM_XML_NODES,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(text, options).map_err(|e| match e {
        roxmltree::Error::NodesLimitReached => refuse(
            "",
            format!(
                "more than {MAX_OSM_XML_NODES} XML nodes; {}",
                crate::json_budget::NOT_READ
            ),
        ),
        e => refuse("", format!("not OpenStreetMap XML: {e}")),
    })?;
    let osm = doc.root_element();
    if osm.tag_name().name() != "osm" {
        return Err(refuse("", "the root element is not <osm>"));
    }
    let mut nodes: HashMap<i64, (f64, f64)> = HashMap::new();
    let mut ways: HashMap<i64, (Vec<i64>, HashMap<String, String>)> = HashMap::new();
    let mut relations = Vec::new();
    let tags = |e: roxmltree::Node| -> HashMap<String, String> {
        e.children()
            .filter(|c| c.has_tag_name("tag"))
            .filter_map(|t| Some((t.attribute("k")?.to_string(), t.attribute("v")?.to_string())))
            .collect()
    };
    let number = |e: roxmltree::Node, a: &str| -> Result<f64, FootprintError> {
        e.attribute(a)
            .and_then(|v| v.parse::<f64>().ok())
            .ok_or_else(|| {
                refuse(
                    format!(
                        "{} {}",
                        e.tag_name().name(),
                        e.attribute("id").unwrap_or("?")
                    ),
                    format!("no number in '{a}'"),
                )
            })
    };
    for e in osm.children().filter(|c| c.is_element()) {
        let id = number(e, "id")? as i64;
        match e.tag_name().name() {
            "node" => {
                nodes.insert(id, (number(e, "lon")?, number(e, "lat")?));
            }
            "way" => {
                let refs = e
                    .children()
                    .filter(|c| c.has_tag_name("nd"))
                    .filter_map(|c| c.attribute("ref")?.parse::<i64>().ok())
                    .collect();
                ways.insert(id, (refs, tags(e)));
            }
            "relation" => {
                let members: Vec<(String, i64, String)> = e
                    .children()
                    .filter(|c| c.has_tag_name("member"))
                    .filter_map(|m| {
                        Some((
                            m.attribute("type")?.to_string(),
                            m.attribute("ref")?.parse().ok()?,
                            m.attribute("role").unwrap_or("").to_string(),
                        ))
                    })
                    .collect();
                relations.push((id, members, tags(e)));
            }
            _ => {}
        }
    }
    let is_building = |t: &HashMap<String, String>| t.get("building").is_some_and(|v| v != "no");
    let coords = |id: &str, refs: &[i64]| -> Result<Vec<(f64, f64)>, FootprintError> {
        refs.iter()
            .map(|r| {
                nodes.get(r).copied().ok_or_else(|| {
                    refuse(
                        id,
                        format!(
                            "node {r} is not in the extract (cut the extract with complete ways)"
                        ),
                    )
                })
            })
            .collect()
    };
    let mut out = Vec::new();
    let mut outer_of_relation = std::collections::HashSet::new();
    relations.sort_by_key(|r| r.0);
    for (rid, members, rtags) in &relations {
        if !(is_building(rtags) && rtags.get("type").is_some_and(|t| t == "multipolygon")) {
            continue;
        }
        let id = format!("relation {rid}");
        let member_ways = |role: &str| -> Vec<i64> {
            members
                .iter()
                .filter(|(t, _, r)| t == "way" && r == role)
                .map(|(_, w, _)| *w)
                .collect()
        };
        let outer_ways = member_ways("outer");
        let holes = member_ways("inner").len();
        outer_of_relation.extend(outer_ways.iter().copied());
        let mut parts = Vec::new();
        for w in &outer_ways {
            let (refs, _) = ways
                .get(w)
                .ok_or_else(|| refuse(&id, format!("outer way {w} is not in the extract")))?;
            parts.push(refs.clone());
        }
        for ring in join_rings(parts) {
            let (outer, unclosed) = ring_of(&id, coords(&id, &ring)?)?;
            out.push(RawBuilding {
                id: id.clone(),
                outer,
                holes,
                unclosed,
                height: rtags.get("height").cloned(),
                levels: rtags.get("building:levels").cloned(),
            });
        }
    }
    let mut way_ids: Vec<&i64> = ways.keys().collect();
    way_ids.sort();
    for wid in way_ids {
        let (refs, t) = &ways[wid];
        if !is_building(t) || outer_of_relation.contains(wid) {
            continue;
        }
        let id = format!("way {wid}");
        let (outer, unclosed) = ring_of(&id, coords(&id, refs)?)?;
        out.push(RawBuilding {
            id,
            outer,
            holes: 0,
            unclosed,
            height: t.get("height").cloned(),
            levels: t.get("building:levels").cloned(),
        });
    }
    Ok(out)
}

/// Ways (node id lists) joined end to end into rings; a way that closes on itself is a ring.
/// What cannot be joined is returned as it is (and closed later as an unclosed ring).
fn join_rings(mut parts: Vec<Vec<i64>>) -> Vec<Vec<i64>> {
    let mut rings = Vec::new();
    while let Some(mut ring) = parts.pop() {
        while ring.len() > 1 && ring.first() != ring.last() {
            let end = *ring.last().expect("not empty");
            let Some(k) = parts
                .iter()
                .position(|p| p.first() == Some(&end) || p.last() == Some(&end))
            else {
                break;
            };
            let mut next = parts.swap_remove(k);
            if next.first() != Some(&end) {
                next.reverse();
            }
            ring.extend(next.into_iter().skip(1));
        }
        rings.push(ring);
    }
    rings
}
