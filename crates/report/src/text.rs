//! The claims for the terminal and as a Markdown table.

use std::fmt::Write as _;

use crate::claims::Claim;

/// The claims as a plain-text table for the terminal.
pub fn claims_text(claims: &[Claim]) -> String {
    let mut s = String::from("paper's claim — measured\n");
    for c in claims {
        let _ = writeln!(s, "{:>3}  {:<13}  {}", c.id, c.verdict(), c.claim);
        let _ = writeln!(s, "{:>3}  {:<13}  {}", "", "", c.measured);
        if let Some(why) = &c.why {
            let _ = writeln!(s, "{:>3}  {:<13}  why: {why}", "", "");
        }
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
    let failing: Vec<&Claim> = claims.iter().filter(|c| c.why.is_some()).collect();
    if !failing.is_empty() {
        s.push_str("\nWhy the claims that do not hold fail, from the runs:\n\n");
        for c in failing {
            let _ = writeln!(
                s,
                "- **{}.** {}",
                c.id,
                c.why.as_deref().unwrap_or_default().replace('\n', " ")
            );
        }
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
