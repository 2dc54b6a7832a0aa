//! The page: one HTML file, its script and style inlined, the run's data in two script
//! blocks (the JSON of [`Meta`] and the base64 of the packed block).

use crate::pack::Packed;
use crate::run::Meta;

/// The page's file name in a run directory.
pub const PAGE_FILE: &str = "view.html";

const TEMPLATE: &str = include_str!("../assets/view.html");
const SCRIPT: &str = include_str!("../assets/view.js");
const STYLE: &str = include_str!("../assets/view.css");

/// The page of `meta`, with its data inlined (`packed`), or fed by the live server
/// (`None`: the page asks `/feed` for it).
pub fn page_html(meta: &Meta, packed: Option<&Packed>) -> String {
    // `</` inside a script block would end it: JSON escapes it as `<\/`.
    let json = serde_json::to_string(meta)
        .unwrap_or_default()
        .replace("</", "<\\/");
    let data = packed.map(Packed::base64).unwrap_or_default();
    let title = html_escape(&meta.name);
    fill(
        TEMPLATE,
        &[
            ("STYLE", STYLE),
            ("SCRIPT", SCRIPT),
            ("TITLE", &title),
            ("META", &json),
            ("DATA", &data),
        ],
    )
}

/// `template` with each `{{NAME}}` replaced by its value, in one pass: a value that
/// holds a `{{…}}` of its own (a scenario's text) stays as it is.
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out =
        String::with_capacity(template.len() + values.iter().map(|v| v.1.len()).sum::<usize>());
    let mut rest = template;
    while let Some(i) = rest.find("{{") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 2..];
        match after.find("}}").map(|j| (&after[..j], j)) {
            Some((name, j)) if values.iter().any(|v| v.0 == name) => {
                out.push_str(values.iter().find(|v| v.0 == name).map_or("", |v| v.1));
                rest = &after[j + 2..];
            }
            _ => {
                out.push_str("{{");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_value_is_not_filled_again() {
        let got = super::fill("a{{X}}b{{Y}}c{{Z}}", &[("X", "{{Y}}"), ("Y", "y")]);
        assert_eq!(got, "a{{Y}}byc{{Z}}");
    }
}
