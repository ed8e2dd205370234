//! `lfgp toy six-state`: the paper's numbers and the go-right fix, as printed.

use std::process::Command;

#[test]
fn six_state_prints_the_reference_numbers_and_the_go_right_fix() {
    let out = Command::new(env!("CARGO_BIN_EXE_lfgp")).args(["toy", "six-state"]).output().expect("run lfgp");
    let stdout = String::from_utf8(out.stdout).expect("utf-8");
    assert!(out.status.success(), "exit {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    let line_with = |prefix: &str| -> &str {
        stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("no line starting {prefix:?} in:\n{stdout}"))
    };
    let first = line_with("after episode 1 ");
    assert!(first.contains("(1 → 5 → 5 → 5 → 5 → 5)"), "{first}");
    assert!(first.contains("Q(1,5) = 2.6999  Q(1,2) = 0.0000"), "{first}");
    let second = line_with("after episode 2 ");
    assert!(second.contains("Q(1,5) = 1.3537  Q(1,2) = 0.3463"), "{second}");
    let third = line_with("after episode 3 ");
    assert!(third.contains("Q(1,5) = 0.4852  Q(1,2) = 0.1336"), "{third}");
    assert!(third.contains("[stopped at sweep 130]"), "{third}");
    // The full table after three episodes, in move order, as the reference prints it.
    let table_start = stdout.find("Q table after the three episodes:").expect("table");
    let table: Vec<&str> = stdout[table_start..].lines().skip(1).take(12).map(str::trim).collect();
    assert_eq!(
        table,
        vec![
            "Q(1,2) =   0.1336",
            "Q(1,5) =   0.4852",
            "Q(2,3) =  -0.3948",
            "Q(2,6) =  -1.3903",
            "Q(3,4) =   0.0000",
            "Q(3,6) =  -1.3949",
            "Q(4,5) =   0.0000",
            "Q(4,6) =   0.0000",
            "Q(5,1) =   0.0000",
            "Q(5,5) =   2.2789",
            "Q(6,1) =  -0.3903",
            "Q(6,6) =   0.0000",
        ]
    );
    let policies: Vec<&str> = stdout.lines().filter(|l| l.starts_with("greedy main policy:")).collect();
    assert_eq!(policies.len(), 2, "{stdout}");
    assert!(policies[0].contains("1 → 5 → 5 → 5 → 5 → 5, true return -1"), "{}", policies[0]);
    assert!(policies[0].contains("local maximum"));
    assert!(policies[1].contains("1 → 2 → 3 → 4 → 5 → 5, true return +1"), "{}", policies[1]);
    let episode4 = line_with("episode 4, the scheduler picks go-right:");
    assert!(episode4.contains("1 → 2 → 3 → 4 → 5 → 1"), "{episode4}");
    let main_after = line_with("main task updated on the shared buffer");
    assert!(main_after.contains("Q(1,5) = 0.4852  Q(1,2) = 1.1448"), "{main_after}");
}
