//! `hil-bench reproduce --quick`: every file, figures that are really drawn, and curves that are
//! exactly what `sim` computes.

use hil_tests::{hil_bench, scratch};

/// Fraction of pixels that are not white, and the number of distinct colours.
fn ink(path: &std::path::Path) -> (f64, usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let inked = pixels.iter().filter(|p| p.iter().take(3).any(|&c| c < 250)).count();
    let mut colours: Vec<&[u8]> = pixels.clone();
    colours.sort();
    colours.dedup();
    (inked as f64 / pixels.len() as f64, colours.len())
}

#[test]
fn reproduce_quick_writes_every_file_and_fig5_black_is_sim() {
    let dir = scratch("reproduce");
    let out = dir.join("results");
    let result = hil_bench(&["reproduce", "--quick", "--model", "both", "--out", out.to_str().unwrap()]);
    assert!(result.status.success());
    for model in ["lagrange", "paper"] {
        let figures = (5..=13).map(|n| format!("fig{n:02}")).chain(["fig_controllers_theta".to_string()]);
        for fig in figures {
            let png = out.join(format!("{fig}_{model}.png"));
            let (share, colours) = ink(&png);
            assert!(share > 0.01 && colours > 4, "{png:?} looks blank: {share} inked, {colours} colours");
        }
        for (group, cases) in [
            ("figs05-07", &["black", "blue", "red"][..]),
            ("figs08-10", &["nc2", "nc5", "nc8"]),
            ("figs11-13", &["np10", "np15", "np20"]),
            ("controllers", &["mpc", "mpc-mu0", "lqr", "lqr-mu0"]),
        ] {
            for case in cases {
                let csv = out.join(format!("{group}_{model}_{case}.csv"));
                let rows = bench::csv::read_rows(&std::fs::read_to_string(&csv).unwrap()).unwrap();
                assert_eq!(rows.len(), 200, "{csv:?}");
            }
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    // Each metrics table: as many cells as columns; a pendulum that fell has no overshoot ("—"),
    // and one that did not cannot have swung past the fall angle (an overshoot of 93.909 rad was
    // printed for one that spun, 0.000 for ones that fell, with no column saying so).
    let mut rows_seen = 0;
    let mut columns = 0;
    for line in report.lines() {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        if line.starts_with("| case | fell |") {
            columns = cells.len();
            assert_eq!(cells[3], "overshoot theta (rad)", "{line}");
            continue;
        }
        if columns == 0 || !line.starts_with('|') || line.starts_with("|---") {
            columns = if line.starts_with('|') { columns } else { 0 };
            continue;
        }
        assert_eq!(cells.len(), columns, "a row of as many cells as columns: {line}");
        match cells[1] {
            "no" => assert!(cells[3].parse::<f64>().unwrap() < std::f64::consts::FRAC_PI_2, "{line}"),
            fell => assert!(fell.starts_with("at ") && cells[3] == "—", "{line}"),
        }
        rows_seen += 1;
    }
    assert!(rows_seen >= 2 * 13, "every curve of both models has its row: {rows_seen}");
    assert!(report.contains("**QP steps**, four kinds"), "the QP columns defined, all four");
    for section in [
        "## Definitions",
        "## Figs. 5-7",
        "## Figs. 8-10",
        "## Figs. 11-13",
        "## The case of Figs. 5-7 under the LQR",
        "## Table 3",
        "## Region of attraction",
        "## Verdicts",
        "Conclusion (3)",
        "Conclusion (4)",
        "Conclusion (5)",
        "Conclusion (6)",
        "under the LQR too",
    ] {
        assert!(report.contains(section), "report.md lacks {section:?}");
    }
    assert!(!std::fs::read_dir(&dir).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().contains("partial")));

    let sim_csv = dir.join("sim.csv");
    assert!(hil_bench(&["sim", "--csv", sim_csv.to_str().unwrap()]).status.success());
    assert!(
        std::fs::read(&sim_csv).unwrap() == std::fs::read(out.join("figs05-07_lagrange_black.csv")).unwrap(),
        "Fig. 5's black curve differs from sim --csv"
    );
    let lqr_csv = dir.join("lqr.csv");
    assert!(hil_bench(&["sim", "--controller", "lqr", "--csv", lqr_csv.to_str().unwrap()]).status.success());
    assert!(
        std::fs::read(&lqr_csv).unwrap() == std::fs::read(out.join("controllers_lagrange_lqr.csv")).unwrap(),
        "the LQR curve differs from sim --controller lqr --csv"
    );
}
