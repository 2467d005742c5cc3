//! What a plan's results are written as: summary.md for a person, JUnit XML for a CI system.

use super::{Plan, PlanResult, Verdict};

/// summary.md: one row per case, each expectation with what was measured.
pub fn summary_markdown(result: &PlanResult, plan: &Plan) -> String {
    let mut s = format!(
        "# hil-bench test {}\n\n{} cases: {} passed, {} failed, {} skipped{}, in {:.1} s.\n\n",
        result.plan,
        plan.cases.len(),
        result.passed,
        result.failed,
        result.skipped,
        if result.interrupted {
            format!("; interrupted, {} not run", plan.cases.len() - result.cases.len())
        } else {
            String::new()
        },
        result.time_s
    );
    s.push_str("| case | verdict | expectations (measured) | time |\n| --- | --- | --- | --- |\n");
    for r in &result.cases {
        let mut checks: Vec<String> = r
            .checks
            .iter()
            .map(|c| format!("{} `{}` ({})", if c.holds { "✓" } else { "✗" }, c.expect.replace('|', "\\|"), c.measured))
            .collect();
        checks.extend(
            r.reasons
                .iter()
                .filter(|why| !r.checks.iter().any(|c| why.starts_with(&c.expect)))
                .map(|why| why.replace('|', "\\|")),
        );
        let verdict = match r.verdict {
            Verdict::Passed => "passed",
            Verdict::Failed => "**FAILED**",
            Verdict::Skipped => "skipped",
        };
        s.push_str(&format!("| {} | {verdict} | {} | {:.1} s |\n", r.name, checks.join("<br>"), r.time_s));
    }
    for case in plan.cases.iter().skip(result.cases.len()) {
        s.push_str(&format!("| {} | not run (interrupted) | | |\n", case.name));
    }
    s
}

fn xml_escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\n' | '\t' | '\r') => s.push(' '),
            c => s.push(c),
        }
    }
    s
}

/// JUnit XML: one testsuite for the plan, one testcase per case; a failed case is a `<failure>`
/// whose message names each violated expectation, its value and its bound; a skipped case (or
/// one an interrupt left unrun) is `<skipped>` with the reason.
pub fn junit_xml(result: &PlanResult, plan: &Plan) -> String {
    let suite = xml_escape(&result.plan);
    let not_run = plan.cases.len() - result.cases.len();
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<testsuites name=\"hil-bench test\" tests=\"{}\" failures=\"{}\" errors=\"0\" skipped=\"{}\" time=\"{:.3}\">\n",
        plan.cases.len(),
        result.failed,
        result.skipped + not_run,
        result.time_s
    ));
    s.push_str(&format!(
        "  <testsuite name=\"{suite}\" tests=\"{}\" failures=\"{}\" errors=\"0\" skipped=\"{}\" time=\"{:.3}\">\n",
        plan.cases.len(),
        result.failed,
        result.skipped + not_run,
        result.time_s
    ));
    for r in &result.cases {
        s.push_str(&format!(
            "    <testcase name=\"{}\" classname=\"{suite}\" time=\"{:.3}\">\n",
            xml_escape(&r.name),
            r.time_s
        ));
        let reasons = xml_escape(&r.reasons.join("; "));
        match r.verdict {
            Verdict::Passed => {}
            Verdict::Failed => s.push_str(&format!(
                "      <failure message=\"{reasons}\" type=\"expectation\">{}</failure>\n",
                xml_escape(&r.reasons.join("\n"))
            )),
            Verdict::Skipped => s.push_str(&format!("      <skipped message=\"{reasons}\"/>\n")),
        }
        let checks: Vec<String> = r
            .checks
            .iter()
            .map(|c| format!("{} measured {}: {}", c.expect, c.measured, if c.holds { "holds" } else { "VIOLATED" }))
            .collect();
        s.push_str(&format!(
            "      <system-out>{}</system-out>\n    </testcase>\n",
            xml_escape(&format!("$ {}\n{}", r.command, checks.join("\n")))
        ));
    }
    for case in plan.cases.iter().skip(result.cases.len()) {
        s.push_str(&format!(
            "    <testcase name=\"{}\" classname=\"{suite}\" time=\"0\">\n      <skipped message=\"not run: the plan was interrupted\"/>\n    </testcase>\n",
            xml_escape(&case.name)
        ));
    }
    s.push_str("  </testsuite>\n</testsuites>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_is_escaped() {
        assert_eq!(xml_escape("a < b && \"c\"\u{1}"), "a &lt; b &amp;&amp; &quot;c&quot; ");
    }
}
