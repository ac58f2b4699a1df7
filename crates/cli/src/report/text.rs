//! The claims for the terminal and as a Markdown table.

use std::fmt::Write as _;

use super::claims::Claim;

/// The claims as a plain-text table for the terminal.
pub fn claims_text(claims: &[Claim]) -> String {
    let mut s = String::from("paper's claim — measured\n");
    for c in claims {
        let _ = writeln!(s, "{:>3}  {:<13}  {}", c.id, c.verdict(), c.claim);
        let _ = writeln!(s, "{:>3}  {:<13}  {}", "", "", c.measured);
    }
    s
}

fn md_cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The claims as a Markdown table.
pub fn claims_markdown(claims: &[Claim]) -> String {
    let mut s =
        String::from("| # | paper's claim | rule | measured | verdict |\n|---|---|---|---|---|\n");
    for c in claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | **{}** |",
            c.id,
            md_cell(&c.claim),
            md_cell(&c.rule),
            md_cell(&c.measured),
            c.verdict()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_cells_escape_pipes() {
        assert_eq!(md_cell("|z11|"), "\\|z11\\|");
    }
}
