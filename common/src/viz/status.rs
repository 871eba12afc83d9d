//! The launcher's status as log lines: what changed since the last report that a
//! person watching the flight should hear of (a stage that stopped, restarted,
//! hung, lost messages, failed on input or missed its deadline).

use std::collections::HashMap;

use crate::control::{StageStatus, StatusReport, Totals};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// What was last reported per stage.
#[derive(Debug, Default)]
pub struct StatusWatch {
    last: HashMap<String, (String, u32, u32, Totals)>,
}

impl StatusWatch {
    /// The news in `report`, one line per stage and change; every stage is news in
    /// the first report.
    pub fn news(&mut self, report: &StatusReport) -> Vec<(Level, String, String)> {
        let mut news = Vec::new();
        for s in &report.stages {
            let previous = self.last.get(&s.name);
            news.extend(
                changes(s, previous)
                    .into_iter()
                    .map(|(l, m)| (l, s.name.clone(), m)),
            );
            self.last.insert(
                s.name.clone(),
                (s.state.clone(), s.restarts, s.hangs, s.totals),
            );
        }
        news
    }
}

fn changes(s: &StageStatus, previous: Option<&(String, u32, u32, Totals)>) -> Vec<(Level, String)> {
    let Some((state, restarts, hangs, t)) = previous else {
        return vec![(
            Level::Info,
            format!("{}: {} (pid {:?})", s.name, s.state, s.pid),
        )];
    };
    let mut out = Vec::new();
    if *state != s.state {
        let level = if s.state == "running" {
            Level::Info
        } else {
            Level::Warning
        };
        out.push((level, format!("{}: {} -> {}", s.name, state, s.state)));
    }
    if s.restarts > *restarts {
        out.push((
            Level::Error,
            format!("{}: restarted ({} so far)", s.name, s.restarts),
        ));
    }
    if s.hangs > *hangs {
        out.push((
            Level::Error,
            format!("{}: hung and killed ({} so far)", s.name, s.hangs),
        ));
    }
    let n = &s.totals;
    for (what, now, was) in [
        ("messages lost (gaps)", n.gaps, t.gaps),
        ("inputs refused (errors)", n.errors, t.errors),
        ("deadline misses", n.deadline_misses, t.deadline_misses),
        ("late ticks", n.late_ticks, t.late_ticks),
    ] {
        if now > was {
            out.push((
                Level::Warning,
                format!("{}: {} {what} ({now} so far)", s.name, now - was),
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage(state: &str, restarts: u32, gaps: u64) -> StageStatus {
        StageStatus {
            name: "icp".into(),
            id: 3,
            pid: Some(42),
            state: state.into(),
            restarts,
            swaps: 0,
            hangs: 0,
            placement: String::new(),
            stats: None,
            totals: Totals {
                gaps,
                ..Totals::default()
            },
        }
    }

    fn report(s: StageStatus) -> StatusReport {
        StatusReport {
            domain: "d".into(),
            uptime_s: 1.0,
            out_dir: String::new(),
            stages: vec![s],
            topics: Vec::new(),
        }
    }

    #[test]
    fn only_what_changed_is_news() {
        let mut w = StatusWatch::default();
        assert_eq!(w.news(&report(stage("running", 0, 0))).len(), 1);
        assert!(w.news(&report(stage("running", 0, 0))).is_empty());
        let news = w.news(&report(stage("running", 1, 3)));
        let lines: Vec<&str> = news.iter().map(|(_, _, m)| m.as_str()).collect();
        assert_eq!(
            lines,
            [
                "icp: restarted (1 so far)",
                "icp: 3 messages lost (gaps) (3 so far)"
            ]
        );
        assert_eq!(news[0].0, Level::Error);
        let news = w.news(&report(stage("exited", 1, 3)));
        assert_eq!(
            news[0],
            (
                Level::Warning,
                "icp".into(),
                "icp: running -> exited".into()
            )
        );
    }
}
