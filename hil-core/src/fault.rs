//! Faults to inject into a run (`hil-bench run --fault SPEC`): their grammar, parsed once here
//! so that hil-bench, controller-proc and can-bridge agree on what a spec means.
//!
//! ```text
//! kill:controller@2s              SIGKILL to a process at 2 s (controller, plant or bridge)
//! stall:controller@2s+300ms       SIGSTOP at 2 s, SIGCONT 300 ms later
//! delay:controller=2ms@1s..3s     the controller holds each answer 2 ms, for samples in [1 s, 3 s)
//! nan:controller@2s..2.5s         the controller answers NaN (one sample if no end is given)
//! force:controller=1e6@2s..2.1s   the controller answers this force (N; nan, inf and -inf too)
//! can-drop:5%                     can-bridge loses 5 % of the frames it reads and of those it writes
//! can-corrupt:1%                  1 % of the frames can-bridge reads arrive with a payload bit flipped
//! delay:link=5ms@1s..2s           the bench's remote-link holds each state 5 ms before it goes out
//! drop:link@1s+500ms              the bench's remote-link sends no state for 500 ms (and takes no force)
//! ```
//! Times count from sample 0 and take a unit: s, ms or us.

use std::fmt;

/// A process a fault can hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    Controller,
    Plant,
    Bridge,
    /// The bench's remote-link (a controller on another computer).
    Link,
}

impl Target {
    /// The process's executable.
    pub fn process(self) -> &'static str {
        match self {
            Target::Controller => "controller-proc",
            Target::Plant => "plant-proc",
            Target::Bridge => "can-bridge",
            Target::Link => "remote-link",
        }
    }

    fn name(self) -> &'static str {
        match self {
            Target::Controller => "controller",
            Target::Plant => "plant",
            Target::Bridge => "bridge",
            Target::Link => "link",
        }
    }
}

/// One fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// SIGKILL to `target` at `at_s`.
    Kill { target: Target, at_s: f64 },
    /// SIGSTOP to `target` at `at_s`, SIGCONT `for_s` later.
    Stall { target: Target, at_s: f64, for_s: f64 },
    /// The controller holds each answer `by_s` for the samples in [from_s, to_s).
    Delay { by_s: f64, from_s: f64, to_s: f64 },
    /// The controller answers `force_n` for the samples in [from_s, to_s).
    Force { force_n: f64, from_s: f64, to_s: f64 },
    /// can-bridge loses this share (0..1) of the frames it reads and of those it writes.
    CanDrop { share: f64 },
    /// This share (0..1) of the frames can-bridge reads have one payload bit flipped.
    CanCorrupt { share: f64 },
    /// The bench's remote-link holds each state `by_s` before it goes out, for the samples in
    /// [from_s, to_s).
    LinkDelay { by_s: f64, from_s: f64, to_s: f64 },
    /// The bench's remote-link sends none of the states in [from_s, to_s), nor takes their forces.
    LinkDrop { from_s: f64, to_s: f64 },
}

/// A spec that does not parse: the spec and what was expected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "--fault {spec:?}: {why} (e.g. kill:controller@2s, stall:controller@2s+300ms, delay:controller=2ms@1s..3s, nan:controller@2s, force:controller=1e6@2s..2.1s, can-drop:5%, can-corrupt:1%)"
)]
pub struct FaultSpecError {
    pub spec: String,
    pub why: String,
}

impl Fault {
    /// When the fault starts, s from sample 0 (0 for the bus faults, which last the whole run).
    pub fn at_s(&self) -> f64 {
        match *self {
            Fault::Kill { at_s, .. } | Fault::Stall { at_s, .. } => at_s,
            Fault::Delay { from_s, .. }
            | Fault::Force { from_s, .. }
            | Fault::LinkDelay { from_s, .. }
            | Fault::LinkDrop { from_s, .. } => from_s,
            Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => 0.0,
        }
    }

    /// The process the fault needs.
    pub fn target(&self) -> Target {
        match *self {
            Fault::Kill { target, .. } | Fault::Stall { target, .. } => target,
            Fault::Delay { .. } | Fault::Force { .. } => Target::Controller,
            Fault::CanDrop { .. } | Fault::CanCorrupt { .. } => Target::Bridge,
            Fault::LinkDelay { .. } | Fault::LinkDrop { .. } => Target::Link,
        }
    }

    /// Whether the target process injects the fault itself (answers held or replaced, a lossy
    /// bus), rather than hil-bench by a signal.
    pub fn injected_by_target(&self) -> bool {
        !matches!(self, Fault::Kill { .. } | Fault::Stall { .. })
    }

    /// Whether sample time `t_s` lies in the fault's window (controller faults).
    pub fn covers(&self, t_s: f64) -> bool {
        match *self {
            Fault::Delay { from_s, to_s, .. }
            | Fault::Force { from_s, to_s, .. }
            | Fault::LinkDelay { from_s, to_s, .. }
            | Fault::LinkDrop { from_s, to_s } => t_s >= from_s && t_s < to_s,
            _ => false,
        }
    }
}

impl std::str::FromStr for Fault {
    type Err = FaultSpecError;

    fn from_str(spec: &str) -> Result<Fault, FaultSpecError> {
        let fail = |why: &str| FaultSpecError { spec: spec.into(), why: why.into() };
        let (kind, rest) = spec.split_once(':').ok_or_else(|| fail("expected KIND:..."))?;
        let target = |name: &str| match name {
            "controller" => Ok(Target::Controller),
            "plant" => Ok(Target::Plant),
            "bridge" => Ok(Target::Bridge),
            "link" => Ok(Target::Link),
            other => Err(fail(&format!("{other:?} is not a process: controller, plant, bridge or link"))),
        };
        fn at(text: &str) -> Option<(&str, &str)> {
            text.split_once('@')
        }
        let at = |text| at(text).ok_or_else(|| fail("expected ...@TIME"));
        let time = |text: &str| duration_s(text).map_err(|why| fail(&why));
        // A window "FROM..TO", or "FROM" for one sample (`one_sample` wide).
        let window = |text: &str, one_sample: Option<f64>| -> Result<(f64, f64), FaultSpecError> {
            match text.split_once("..") {
                Some((from, to)) => {
                    let (from_s, to_s) = (time(from)?, time(to)?);
                    if to_s <= from_s {
                        return Err(fail("the window's end must come after its start"));
                    }
                    Ok((from_s, to_s))
                }
                None => match one_sample {
                    Some(width_s) => time(text).map(|from_s| (from_s, from_s + width_s)),
                    None => Err(fail("expected a window FROM..TO, e.g. 1s..3s")),
                },
            }
        };
        let share = |text: &str| -> Result<f64, FaultSpecError> {
            let number = text.strip_suffix('%').ok_or_else(|| fail("expected a share in %, e.g. 5%"))?;
            let percent: f64 = number.parse().map_err(|_| fail(&format!("{number:?} is not a number")))?;
            if !(percent > 0.0 && percent <= 100.0) {
                return Err(fail(&format!("{percent} % is out of range: 0 < share <= 100 %")));
            }
            Ok(percent / 100.0)
        };
        match kind {
            "kill" => {
                let (who, when) = at(rest)?;
                Ok(Fault::Kill { target: target(who)?, at_s: time(when)? })
            }
            "stall" => {
                let (who, when) = at(rest)?;
                let (start, length) = when.split_once('+').ok_or_else(|| fail("expected stall:PROCESS@TIME+LENGTH"))?;
                let for_s = time(length)?;
                if for_s <= 0.0 {
                    return Err(fail("the stall must last longer than 0"));
                }
                Ok(Fault::Stall { target: target(who)?, at_s: time(start)?, for_s })
            }
            "delay" => {
                let (who, when) = at(rest)?;
                let (who, by) = who.split_once('=').ok_or_else(|| fail("expected delay:controller=LENGTH@FROM..TO"))?;
                let (from_s, to_s) = window(when, None)?;
                match target(who)? {
                    Target::Controller => Ok(Fault::Delay { by_s: time(by)?, from_s, to_s }),
                    Target::Link => Ok(Fault::LinkDelay { by_s: time(by)?, from_s, to_s }),
                    _ => Err(fail("only the controller's answers and the remote link's states can be delayed")),
                }
            }
            "drop" => {
                let (who, when) = at(rest)?;
                if target(who)? != Target::Link {
                    return Err(fail("drop: acts on the remote link (drop:link@1s+500ms); the bus has can-drop"));
                }
                let (from_s, to_s) = match when.split_once('+') {
                    Some((start, length)) => {
                        let (from_s, for_s) = (time(start)?, time(length)?);
                        if for_s <= 0.0 {
                            return Err(fail("the drop must last longer than 0"));
                        }
                        (from_s, from_s + for_s)
                    }
                    None => window(when, None)?,
                };
                Ok(Fault::LinkDrop { from_s, to_s })
            }
            "nan" | "force" => {
                let (who, when) = at(rest)?;
                let (who, force_n) = if kind == "nan" {
                    (who, f64::NAN)
                } else {
                    let (who, value) =
                        who.split_once('=').ok_or_else(|| fail("expected force:controller=NEWTONS@FROM..TO"))?;
                    (
                        who,
                        value
                            .parse::<f64>()
                            .map_err(|_| fail(&format!("{value:?} is not a force (a number, nan, inf or -inf)")))?,
                    )
                };
                if target(who)? != Target::Controller {
                    return Err(fail("only the controller's answers can be replaced"));
                }
                let (from_s, to_s) = window(when, Some(ONE_SAMPLE_S))?;
                Ok(Fault::Force { force_n, from_s, to_s })
            }
            "can-drop" => Ok(Fault::CanDrop { share: share(rest)? }),
            "can-corrupt" => Ok(Fault::CanCorrupt { share: share(rest)? }),
            other => Err(fail(&format!(
                "{other:?} is not a fault: kill, stall, delay, nan, force, can-drop, can-corrupt or drop"
            ))),
        }
    }
}

/// A force fault's window when only its start is given: one sample, any width below the shortest
/// control period the configuration allows.
const ONE_SAMPLE_S: f64 = 1e-6;

impl fmt::Display for Fault {
    /// The spec in canonical form (what the processes are handed; it parses back to the same
    /// fault), times in seconds.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let secs = |s: f64| format!("{s}s");
        match *self {
            Fault::Kill { target, at_s } => write!(f, "kill:{}@{}", target.name(), secs(at_s)),
            Fault::Stall { target, at_s, for_s } => write!(f, "stall:{}@{}+{}", target.name(), secs(at_s), secs(for_s)),
            Fault::Delay { by_s, from_s, to_s } => {
                write!(f, "delay:controller={}@{}..{}", secs(by_s), secs(from_s), secs(to_s))
            }
            // A one-sample window (`@FROM` alone) prints as typed: its computed end may lie past
            // the last time a spec may name (FROM = 1e6 s) and would not parse back.
            // A NaN force is written as the user typed it, `nan:controller@...`.
            Fault::Force { force_n, from_s, to_s } => {
                let kind =
                    if force_n.is_nan() { "nan:controller".to_string() } else { format!("force:controller={force_n}") };
                match to_s == from_s + ONE_SAMPLE_S {
                    true => write!(f, "{kind}@{}", secs(from_s)),
                    false => write!(f, "{kind}@{}..{}", secs(from_s), secs(to_s)),
                }
            }
            Fault::CanDrop { share } => write!(f, "can-drop:{}%", share * 100.0),
            Fault::CanCorrupt { share } => write!(f, "can-corrupt:{}%", share * 100.0),
            Fault::LinkDelay { by_s, from_s, to_s } => {
                write!(f, "delay:link={}@{}..{}", secs(by_s), secs(from_s), secs(to_s))
            }
            Fault::LinkDrop { from_s, to_s } => write!(f, "drop:link@{}..{}", secs(from_s), secs(to_s)),
        }
    }
}

/// "2s", "300ms", "500us", "10m" → seconds (finite, >= 0, at most a day).
pub fn duration_s(text: &str) -> Result<f64, String> {
    // Divided, not multiplied by 1e-3: 300ms is then exactly the double nearest 0.3 s.
    let (number, per_second) = if let Some(n) = text.strip_suffix("ms") {
        (n, 1e3)
    } else if let Some(n) = text.strip_suffix("us") {
        (n, 1e6)
    } else if let Some(n) = text.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = text.strip_suffix('m') {
        (n, 1.0 / 60.0)
    } else if let Some(n) = text.strip_suffix('h') {
        (n, 1.0 / 3600.0)
    } else {
        return Err(format!("{text:?} needs a unit: s, ms, us, m or h"));
    };
    let value: f64 = number.parse().map_err(|_| format!("{number:?} is not a number"))?;
    let seconds = value / per_second;
    // As long as a run may last (run.duration_s): a weekend's soak is 48h.
    if !(0.0..=1e6).contains(&seconds) {
        return Err(format!("{text} is out of range: 0 <= time <= 1e6 s (277h)"));
    }
    Ok(seconds)
}

/// A tiny deterministic random source (xorshift64*), for bus faults that must not allocate or
/// lock in the frame loop and must give the same pattern for the same seed.
#[derive(Clone, Copy, Debug)]
pub struct Dice(u64);

impl Dice {
    pub fn new(seed: u64) -> Dice {
        Dice(seed.max(1))
    }

    /// The state after `state` (for a source shared through an atomic).
    pub fn step(mut state: u64) -> u64 {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state
    }

    /// The number a state stands for, uniform in [0, 2^64).
    pub fn output(state: u64) -> u64 {
        state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Whether a number from `output` falls within `share` (0..1) of the range.
    pub fn within(number: u64, share: f64) -> bool {
        (number >> 11) as f64 * (1.0 / (1u64 << 53) as f64) < share
    }

    /// The next number, uniform in [0, 2^64).
    pub fn next_u64(&mut self) -> u64 {
        self.0 = Dice::step(self.0);
        Dice::output(self.0)
    }

    /// True with probability `share`.
    pub fn roll(&mut self, share: f64) -> bool {
        Dice::within(self.next_u64(), share)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_issues_examples_parse_and_print_back_to_the_same_fault() {
        let cases = [
            ("kill:controller@2s", Fault::Kill { target: Target::Controller, at_s: 2.0 }),
            ("kill:bridge@2s", Fault::Kill { target: Target::Bridge, at_s: 2.0 }),
            ("stall:controller@2s+300ms", Fault::Stall { target: Target::Controller, at_s: 2.0, for_s: 0.3 }),
            ("delay:controller=2ms@1s..3s", Fault::Delay { by_s: 0.002, from_s: 1.0, to_s: 3.0 }),
            ("force:controller=1e6@2s..2.1s", Fault::Force { force_n: 1e6, from_s: 2.0, to_s: 2.1 }),
            // Found by fuzz/run: the one-sample window's end at the last time must print back.
            ("force:controller=126@1e6s", Fault::Force { force_n: 126.0, from_s: 1e6, to_s: 1e6 + 1e-6 }),
            ("can-drop:5%", Fault::CanDrop { share: 0.05 }),
            ("can-corrupt:1%", Fault::CanCorrupt { share: 0.01 }),
        ];
        for (spec, fault) in cases {
            let parsed: Fault = spec.parse().unwrap();
            assert_eq!(parsed, fault, "{spec}");
            assert_eq!(parsed.to_string().parse::<Fault>().unwrap(), fault, "{spec} → {parsed}");
            assert!(parsed.to_string().len() <= spec.len() + 8, "{spec} prints as {parsed}");
        }
        let Fault::Force { force_n, from_s, to_s } = "nan:controller@2s".parse().unwrap() else { panic!() };
        assert!(force_n.is_nan() && from_s == 2.0 && to_s > 2.0 && to_s < 2.001);
        // Echoed as typed (it was `force:controller=NaN@2s`).
        for spec in ["nan:controller@2s", "nan:controller@1.5s..1.6s"] {
            assert_eq!(spec.parse::<Fault>().unwrap().to_string(), spec);
        }
        assert_eq!("force:controller=nan@2s".parse::<Fault>().unwrap().to_string(), "nan:controller@2s");
    }

    #[test]
    fn bad_specs_are_refused_naming_what_is_wrong() {
        for (spec, says) in [
            ("kill:controller", "@TIME"),
            ("kill:controller@2", "needs a unit"),
            ("kill:motor@2s", "not a process"),
            ("stall:controller@2s", "+LENGTH"),
            ("stall:controller@2s+0s", "longer than 0"),
            ("delay:controller=2ms@3s..1s", "after its start"),
            ("delay:plant=2ms@1s..3s", "only the controller"),
            ("force:controller=big@1s", "not a force"),
            ("can-drop:5", "share in %"),
            ("can-drop:150%", "out of range"),
            ("explode:controller@1s", "not a fault"),
            ("kill:controller@-1s", "out of range"),
        ] {
            let error = spec.parse::<Fault>().unwrap_err().to_string();
            assert!(error.contains(spec) && error.contains(says), "{spec}: {error}");
        }
    }

    #[test]
    fn dice_roll_the_share_they_are_given() {
        let mut dice = Dice::new(7);
        let hits = (0..100_000).filter(|_| dice.roll(0.05)).count();
        // 100 000 trials at p = 0.05: σ ≈ 69, so ±500 is more than 7σ.
        assert!((4_500..=5_500).contains(&hits), "{hits}");
    }
}
