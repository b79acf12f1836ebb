//! docs/log-format.md lists the simulated log's columns as the column table writes them
//! (`sim::COLUMN_GROUPS`): the table is the one place a column is named, given its unit and
//! meaning, and read from the simulator's state. Regenerate the lists with
//! `WINDWARD_BLESS=1 cargo test -p windward-core --test log_columns_doc`.
use std::path::Path;
use windward_core::sim::{self, columns_markdown};

const BLOCKS: [(&str, &[sim::Group]); 2] = [
    (
        "boat",
        &[
            sim::BOAT_COLUMNS,
            sim::CONTROL_COLUMNS,
            sim::FEED_FORWARD_GROUP,
        ],
    ),
    (
        "truth",
        &[
            sim::TRUTH_COLUMNS,
            &sim::SOURCE_COLUMNS,
            sim::WEATHER_COLUMNS,
        ],
    ),
];

#[test]
fn the_docs_list_the_columns_the_table_writes() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/log-format.md");
    let mut text = std::fs::read_to_string(&path).expect("docs/log-format.md");
    for (name, groups) in BLOCKS {
        let open = format!("<!-- columns: {name} (generated from sim::COLUMN_GROUPS) -->\n");
        let close = "<!-- /columns -->";
        let a = text
            .find(&open)
            .unwrap_or_else(|| panic!("no {open:?} in the docs"))
            + open.len();
        let b = a + text[a..].find(close).expect("the block's end");
        let want = columns_markdown(groups);
        if std::env::var_os("WINDWARD_BLESS").is_some() {
            text.replace_range(a..b, &want);
            std::fs::write(&path, &text).expect("writes the docs");
        } else {
            assert_eq!(
                text[a..b],
                want,
                "docs/log-format.md's {name} columns are stale: regenerate them with \
                 WINDWARD_BLESS=1 cargo test -p windward-core --test log_columns_doc"
            );
        }
    }
}

#[test]
fn a_log_has_the_table_columns_once_each_in_the_tables_order() {
    let scn: sim::Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(
        include_str!("data/thesis-quarter-turn.json"),
    )
    .unwrap()
    .resolve()
    .unwrap();
    let mut scn = scn;
    scn.duration_s = 2.0;
    let log = sim::run(&scn).unwrap();
    let cols = sim::log_columns(&scn.vessel, false);
    let names: Vec<&str> = cols.iter().map(|(n, _, _)| n.as_str()).collect();
    assert_eq!(log.names, names);
    let unique: std::collections::HashSet<_> = names.iter().collect();
    assert_eq!(unique.len(), names.len());
    assert!(names.contains(&"port_throttle_pct") && names.contains(&"true_stbd_thrust_n"));
}

#[test]
fn the_pure_step_gives_the_log_run_writes() {
    let mut scn: sim::Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(
        include_str!("data/thesis-quarter-turn.json"),
    )
    .unwrap()
    .resolve()
    .unwrap();
    scn.duration_s = 30.0;
    let log = sim::run(&scn).unwrap();
    let (simulator, mut state) = sim::Simulator::new(&scn).unwrap();
    let cols = sim::log_columns(&scn.vessel, false);
    let mut rows = Vec::new();
    for _ in 0..simulator.updates() {
        let (next, row) = simulator.step(&state).unwrap();
        state = next;
        rows.extend(row);
    }
    assert_eq!(rows.len(), log.len());
    assert_eq!(rows.len(), simulator.rows());
    for (j, (name, c, i)) in cols.iter().enumerate() {
        if name.starts_with("true_weather_") {
            continue; // filled after the run, from the whole log
        }
        let th = &scn.vessel.thrusters[*i];
        for (k, row) in rows.iter().enumerate() {
            let (a, b) = ((c.get)(row, th, *i), log.columns[j][k]);
            assert!(
                a == b || (a.is_nan() && b.is_nan()),
                "{name} at row {k}: {a} vs {b}"
            );
        }
    }
}
