//! Self-contained HTML reports: one page per run or sweep that an engineer can send on, with
//! the summary, the tables, the plots as inline SVG, the X-ray views as inline PNG and the
//! scenario. The pages are minijinja templates (`templates/`), rendered with HTML escaping, so
//! nothing the user wrote (a description, a file name) can break the page.

pub mod fault_sweep_page;
pub mod page;
pub mod plots;
pub mod run_page;
pub mod sweep_page;

use std::path::Path;

use crate::error::{Error, Result, ResultExt};
use base64::Engine as _;

/// The page template, compiled into the binary (a report must not depend on files beside it).
const PAGE_TEMPLATE: &str = include_str!("templates/page.html");

/// Render a page. The template's name ends in `.html`, so minijinja escapes every value but
/// the SVG figures, which the twin drew itself and the template marks safe.
pub fn render(page: &page::Page) -> Result<String> {
    let mut env = minijinja::Environment::new();
    env.add_template("page.html", PAGE_TEMPLATE)
        .map_err(|e| Error::environment(format!("the HTML report's template: {e:#}")))?;
    env.get_template("page.html")
        .and_then(|t| t.render(page))
        .map_err(|e| Error::environment(format!("cannot render the HTML report: {e:#}")))
}

/// Write a page atomically, creating its folder.
pub fn write(path: &Path, html: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).environment(format!("cannot create {}", dir.display()))?;
    }
    imaging::io::write_atomic(path, html.as_bytes())
        .environment(format!("cannot write the HTML report {}", path.display()))
}

/// A PNG as a `data:` URL for an `<img>`.
pub fn png_data_url(png: &[u8]) -> String {
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

/// An RGB image as a PNG `data:` URL, scaled down to at most `max_px` on its longer side (a
/// report's view need not carry every detector pixel).
pub fn rgb_data_url(image: &image::RgbImage, max_px: u32) -> Result<String> {
    let (w, h) = image.dimensions();
    let scaled;
    let image = if w.max(h) > max_px {
        let f = f64::from(max_px) / f64::from(w.max(h));
        let (sw, sh) = (
            ((f64::from(w) * f).round() as u32).max(1),
            ((f64::from(h) * f).round() as u32).max(1),
        );
        scaled = image::imageops::resize(image, sw, sh, image::imageops::FilterType::Triangle);
        &scaled
    } else {
        image
    };
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .environment("cannot encode a view for the HTML report")?;
    Ok(png_data_url(&png))
}

/// A scenario as resolved (every default filled in), as the TOML a page shows.
pub fn scenario_toml(scenario: &sim::scenario::Scenario) -> String {
    toml::to_string_pretty(scenario)
        .unwrap_or_else(|e| format!("(the scenario could not be written as TOML: {e})"))
}

/// The version line of every page: the version and the commit it was built from.
pub const BUILT_BY: &str = concat!(
    "robossis ",
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("ROBOSSIS_COMMIT"),
    ")"
);

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::page::{Block, Page, Section, Table, Verdict};
    use super::*;

    fn page_with(description: &str, blocks: Vec<Block>) -> Page {
        Page {
            title: "t".into(),
            subtitle: description.into(),
            verdict: Verdict {
                passed: false,
                text: "Failed: a & b".into(),
            },
            sections: vec![Section {
                id: "s".into(),
                heading: "S".into(),
                blocks,
            }],
            built_by: BUILT_BY.into(),
        }
    }

    #[test]
    fn what_the_user_wrote_is_escaped_and_only_the_figures_are_not() {
        let mut table = Table::new(&["a<b"]);
        table.row(vec!["<i>x</i>".into()], true);
        let html = render(&page_with(
            "<script>alert(1)</script>",
            vec![
                Block::Table(table),
                Block::Figure {
                    svg: "<svg id=\"plot\"></svg>".into(),
                    caption: "c > d".into(),
                },
                Block::Code {
                    text: "description = \"<b>\"".into(),
                },
            ],
        ))
        .expect("rendered");
        assert!(!html.contains("<script>alert"), "{html}");
        assert!(
            html.contains("&lt;script&gt;alert(1)&lt;&#x2f;script&gt;"),
            "{html}"
        );
        assert!(html.contains("<svg id=\"plot\"></svg>"));
        assert!(html.contains("c &gt; d") && html.contains("a &amp; b"));
        assert!(html.contains("<tr class=\"failing\"><td>&lt;i&gt;x&lt;&#x2f;i&gt;</td></tr>"));
        assert!(html.contains("class=\"verdict failed\""));
    }

    #[test]
    fn a_wide_view_is_scaled_to_the_longest_side_and_kept_whole() {
        let image = image::RgbImage::from_pixel(1000, 500, image::Rgb([10, 20, 30]));
        let url = rgb_data_url(&image, 400).expect("encoded");
        let b64 = url
            .strip_prefix("data:image/png;base64,")
            .expect("a PNG data URL");
        let png = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .expect("base64");
        let back = image::load_from_memory(&png).expect("a PNG").to_rgb8();
        assert_eq!(back.dimensions(), (400, 200));
        assert_eq!(back.get_pixel(200, 100), &image::Rgb([10, 20, 30]));
    }
}
