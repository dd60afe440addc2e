//! Reports: measured vs predicted modes, as JSON, HTML and Markdown, with plots.

pub mod plots;
