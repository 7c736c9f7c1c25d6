//! The person at the terminal of `aquabot run` / `aquabot episode`: a reset that cannot get the
//! object back into the jaws asks them on standard error and waits for a line on standard input.
//! A closed input (a campaign started with `</dev/null`, or by a service) is nobody to ask: the
//! reset attempt fails and the campaign goes on.

use std::io::BufRead;
use std::sync::Arc;

use aquabot_engine::core::operator::{Answer, Operator};

/// Asks on stderr, above the progress bar when there is one.
pub(crate) struct Terminal {
    pub bar: Option<indicatif::ProgressBar>,
}

impl Operator for Terminal {
    fn ask(&self, question: &str) -> Answer {
        let say = || {
            eprintln!("\n*** {question}.\n*** Press Enter when done (or type `no` and Enter to fail this reset):");
        };
        match &self.bar {
            Some(bar) => bar.suspend(say),
            None => say(),
        }
        let mut line = String::new();
        match std::io::stdin().lock().read_line(&mut line) {
            Ok(0) => Answer::Nobody("standard input is closed".into()),
            Err(e) => Answer::Nobody(format!("cannot read standard input: {e}")),
            Ok(_) if matches!(line.trim().to_ascii_lowercase().as_str(), "no" | "n") => Answer::Declined,
            Ok(_) => Answer::Done,
        }
    }
}

/// The terminal's person, for a run without a progress bar.
pub(crate) fn terminal_operator() -> Arc<dyn Operator> {
    Arc::new(Terminal { bar: None })
}
