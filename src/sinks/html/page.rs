//! The one shape of every HTML report: a title, a verdict, and sections of text, lists, tables,
//! figures (inline SVG), images (inline PNG) and code (the scenario), which the template lays
//! out. Built by `run_page`, `sweep_page` and `fault_sweep_page`.

use serde::Serialize;

/// A whole report page.
#[derive(Debug, Serialize)]
pub struct Page {
    /// The page's title (the scenario or sweep name).
    pub title: String,
    /// One line under it (the scenario's or sweep's description).
    pub subtitle: String,
    /// Passed or not, and why.
    pub verdict: Verdict,
    /// The sections, in order; the page's contents list links to each.
    pub sections: Vec<Section>,
    /// The version and commit that wrote the page.
    pub built_by: String,
}

/// Whether the run or sweep passed, and the one line that says so.
#[derive(Debug, Serialize)]
pub struct Verdict {
    /// Passed (green) or not (red).
    pub passed: bool,
    /// What passed or what failed, with what to do.
    pub text: String,
}

/// One section of a page.
#[derive(Debug, Serialize)]
pub struct Section {
    /// The anchor the contents link to.
    pub id: String,
    /// Its heading.
    pub heading: String,
    /// Its contents, in order.
    pub blocks: Vec<Block>,
}

impl Section {
    /// A section with no blocks yet.
    pub fn new(id: &str, heading: &str) -> Self {
        Section {
            id: id.to_string(),
            heading: heading.to_string(),
            blocks: Vec::new(),
        }
    }

    /// A section of one preformatted text (a console summary, a scenario file).
    pub fn code(id: &str, heading: &str, text: impl Into<String>) -> Self {
        Section::new(id, heading).with(Block::Code { text: text.into() })
    }

    /// Add a block.
    pub fn with(mut self, block: Block) -> Self {
        self.blocks.push(block);
        self
    }
}

/// A part of a section.
#[derive(Debug, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Block {
    /// A paragraph.
    Text {
        /// Its text.
        text: String,
    },
    /// A bulleted list.
    List {
        /// One line per item.
        items: Vec<String>,
    },
    /// A table.
    Table(Table),
    /// A plot as inline SVG, with its caption.
    Figure {
        /// The SVG document (drawn by `plots`, so marked safe in the template).
        svg: String,
        /// What it shows.
        caption: String,
    },
    /// An image as a `data:` URL, with its caption.
    Image {
        /// The `data:image/png;base64,...` URL (base64 only: the template leaves it unescaped).
        src: String,
        /// What it shows.
        caption: String,
    },
    /// Preformatted text (a scenario file, a console summary).
    Code {
        /// The text.
        text: String,
    },
}

/// A table of strings.
#[derive(Debug, Default, Serialize)]
pub struct Table {
    /// The column headings.
    pub header: Vec<String>,
    /// The rows, each as long as the header.
    pub rows: Vec<Vec<String>>,
    /// Rows to mark as failing (red), by index.
    pub failing: Vec<usize>,
}

impl Table {
    /// A table with these headings and no rows.
    pub fn new(header: &[&str]) -> Self {
        Table {
            header: header.iter().map(ToString::to_string).collect(),
            ..Table::default()
        }
    }

    /// Add a row; `failing` marks it red.
    pub fn row(&mut self, cells: Vec<String>, failing: bool) {
        if failing {
            self.failing.push(self.rows.len());
        }
        self.rows.push(cells);
    }
}
