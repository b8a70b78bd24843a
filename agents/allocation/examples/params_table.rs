//! Prints every method parameter (key, default, unit, meaning) as the Markdown table of
//! docs/fidelity.md's "Parameters" section: `cargo run -p allocation --example params_table`.

use allocation::dtag::DtagConfig;
use allocation::interference::InterferenceRule;
use allocation::params::Params;
use allocation::saude::SaudeConfig;
use allocation::ssi::SsiConfig;

fn rows<P: Params + Default>(section: &str) {
    let defaults = P::default().entries();
    for (info, (_, value)) in P::info().iter().zip(defaults) {
        let unit = if info.unit.is_empty() { "-" } else { info.unit };
        println!("| `{section}.{}` | {value} | {unit} | {} |", info.key, info.doc);
    }
}

fn main() {
    println!("| key | default | unit | meaning |");
    println!("|---|---|---|---|");
    rows::<SaudeConfig>("saude");
    rows::<SsiConfig>("dtap");
    rows::<SsiConfig>("dtas");
    rows::<DtagConfig>("dtag");
    rows::<InterferenceRule>("interference");
}
