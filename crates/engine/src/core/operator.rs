//! A person at the pool whom the engine can ask for help: a `regrasp` reset step whose
//! attempts left the jaws empty asks them to hand the object to the robot. The CLI asks on its
//! terminal; the loop holds the robot still while it waits, and records the question and the
//! answer with the trial.

/// What the person said.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Answer {
    /// Done as asked.
    Done,
    /// Said no.
    Declined,
    /// Nobody can answer (no operator, input closed), and why.
    Nobody(String),
}

impl Answer {
    /// The name recorded in the `operator_answered` event.
    pub fn name(&self) -> &'static str {
        match self {
            Answer::Done => "done",
            Answer::Declined => "declined",
            Answer::Nobody(_) => "nobody",
        }
    }
}

/// Someone the engine can ask.
pub trait Operator: Send + Sync {
    /// Asks `question` and waits for the answer. It blocks: the loop calls it off its own
    /// thread, and stops waiting on Ctrl-C.
    fn ask(&self, question: &str) -> Answer;
}
