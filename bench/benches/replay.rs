//! `hil-bench replay`'s work per sample, over a minute of the 1 kHz loop's records: each timing
//! line parsed, the plant stepped through its recorded times, the row formatted as the CSV has it
//! (the command adds only the files' reading and writing). Records made from `sim` of the 1 kHz
//! preset with a wake-up 20-26 µs and an answer applied 40 µs after it, every 50th sample a miss.

use bench::replay::{Pacing, Replayer, format_row};
use bench::timing::{TimingRow, parse_line};
use divan::{Bencher, black_box};
use hil_core::{Config, ControllerKind};

fn main() {
    divan::main();
}

/// The records of a minute at 1 kHz, as the timing file's lines.
fn records(config: &Config) -> Vec<String> {
    let sim = bench::sim::simulate(config, ControllerKind::Mpc).unwrap();
    let mut held = 0.0;
    sim.rows
        .iter()
        .enumerate()
        .map(|(k, row)| {
            let scheduled_ns = k as i64 * 1_000_000;
            let woke_ns = scheduled_ns + 20_000 + (k as i64 % 7) * 1_000;
            let missed = k % 50 == 49;
            if !missed {
                held = row.force_n;
            }
            let r = TimingRow {
                seq: k as u64,
                scheduled_ns,
                woke_ns,
                answer_sent_ns: Some(woke_ns + 30_000),
                applied_ns: (!missed).then_some(woke_ns + 40_000),
                missed,
                force_n: held,
                answer_force_n: Some(row.force_n),
                force_flags: 0,
                safe: false,
            };
            let mut line = Vec::new();
            bench::csv::Line::write(&r, &mut line).unwrap();
            String::from_utf8(line).unwrap().trim_end().to_string()
        })
        .collect()
}

#[divan::bench(sample_count = 10)]
fn one_minute_at_1khz(bencher: Bencher) {
    let preset = Config::from_toml_str(bench::soak::PRESET).unwrap();
    let config = preset.with_sets(&["run.duration_s=60".into()]).unwrap();
    let lines = records(&config);
    assert_eq!(lines.len(), 60_000);
    let mut out = Vec::with_capacity(160);
    bencher.bench_local(|| {
        let mut replayer = Replayer::new(&config, Pacing::RealTime);
        let mut bytes = 0;
        for (i, line) in lines.iter().enumerate() {
            let record = parse_line(i + 2, line).unwrap();
            format_row(&replayer.sample(&record).unwrap(), &mut out);
            bytes += out.len();
        }
        black_box(bytes)
    });
}
