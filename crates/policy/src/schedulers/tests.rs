use super::*;
use lfgp_core::tasks::MAIN_TASKS;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Pearson's chi-square statistic of observed counts against expected probabilities.
fn chi_square(counts: &[u64], probabilities: &[f64]) -> f64 {
    let n: u64 = counts.iter().sum();
    counts
        .iter()
        .zip(probabilities)
        .filter(|(_, p)| **p > 0.0)
        .map(|(&c, &p)| {
            let expected = p * n as f64;
            (c as f64 - expected).powi(2) / expected
        })
        .sum()
}

/// Runs `episodes` full episodes and counts the chosen task of every decision.
fn decision_counts(scheduler: &mut dyn Scheduler, episodes: usize, rng: &mut ChaCha8Rng) -> Vec<u64> {
    let mut counts = vec![0u64; scheduler.tasks().len()];
    for _ in 0..episodes {
        scheduler.begin_episode();
        for _ in 0..DECISIONS_PER_EPISODE {
            counts[scheduler.choose(rng).unwrap().index] += 1;
        }
        scheduler.end_episode(&[]).unwrap();
    }
    counts
}

#[test]
fn episode_constants_match_the_reference() {
    assert_eq!(PERIOD, 45);
    assert_eq!(DECISIONS_PER_EPISODE, 8);
    let decision_steps: Vec<usize> = (0..EPISODE_STEPS).filter(|&s| is_decision_step(s)).collect();
    assert_eq!(decision_steps, vec![0, 45, 90, 135, 180, 225, 270, 315]);
}

#[test]
fn names_parse_and_unknown_names_are_refused() {
    for (kind, name) in SchedulerKind::ALL.into_iter().zip(SchedulerKind::NAMES) {
        assert_eq!(name.parse::<SchedulerKind>().unwrap(), kind);
        assert_eq!(kind.to_string(), name);
        let scheduler = AnyScheduler::new(kind, Task::Stack).unwrap();
        assert_eq!(scheduler.kind(), kind);
    }
    let err = "lfgp_wrs".parse::<SchedulerKind>().unwrap_err();
    assert_eq!(err, SchedulerError::UnknownKind("lfgp_wrs".into()));
    assert!(err.to_string().contains("wrs_hc"), "{err}");
}

#[test]
fn weighted_random_probabilities() {
    let six = WeightedRandom::new(task_list(Task::Stack)).unwrap();
    assert_eq!(six.probabilities(), &[0.1, 0.1, 0.5, 0.1, 0.1, 0.1]);
    let seven = WeightedRandom::new(task_list(Task::Insert)).unwrap();
    assert_eq!(seven.probabilities().len(), 7);
    assert_eq!(seven.probabilities()[2], 0.5);
    for (i, &p) in seven.probabilities().iter().enumerate() {
        if i != 2 {
            assert!((p - 1.0 / 12.0).abs() < 1e-15);
        }
    }
    assert!(matches!(WeightedRandom::new(vec![Task::Stack]), Err(SchedulerError::InvalidParameter(_))));
}

#[test]
fn weighted_random_frequencies_pass_chi_square() {
    // 8000 episodes × 8 decisions = 64k draws. The 0.999 quantile of chi-square with 5 degrees of
    // freedom is 20.5; a biased sampler (e.g. main at 0.45) gives a statistic in the hundreds.
    let mut scheduler = WeightedRandom::new(task_list(Task::Stack)).unwrap();
    let mut r = rng(7);
    let counts = decision_counts(&mut scheduler, 8000, &mut r);
    let stat = chi_square(&counts, scheduler.probabilities());
    assert!(stat < 20.5, "chi-square {stat} for counts {counts:?}");
    let main_share = counts[2] as f64 / 64000.0;
    assert!((main_share - 0.5).abs() < 0.01, "main share {main_share}");
}

#[test]
fn handcrafted_lists_are_the_reference_lists() {
    let stack = vec![
        [4, 3, 2, 0, 4, 3, 2, 0],
        [4, 3, 5, 2, 0, 4, 3, 5],
        [3, 2, 0, 3, 2, 0, 3, 2],
        [2, 0, 2, 0, 2, 0, 2, 0],
        [5, 2, 0, 5, 2, 0, 5, 2],
    ];
    for main in [Task::Stack, Task::UnstackStack, Task::Bring] {
        assert_eq!(handcrafted_lists(main).unwrap(), stack);
    }
    let insert = vec![
        [5, 4, 2, 0, 5, 4, 2, 0],
        [5, 4, 6, 2, 0, 5, 4, 6],
        [4, 2, 0, 4, 2, 0, 4, 2],
        [2, 0, 2, 0, 2, 0, 2, 0],
        [6, 2, 0, 6, 2, 0, 6, 2],
        [3, 2, 0, 3, 2, 0, 3, 2],
        [5, 4, 3, 2, 0, 5, 4, 3],
    ];
    assert_eq!(handcrafted_lists(Task::Insert).unwrap(), insert);
    // The indices mean what the reference says in the task lists.
    let stack_tasks = task_list(Task::Stack);
    assert_eq!(stack_tasks[3], Task::Lift);
    assert_eq!(stack_tasks[4], Task::Reach);
    assert_eq!(stack_tasks[5], Task::MoveObject);
    let insert_tasks = task_list(Task::Insert);
    assert_eq!(&insert_tasks[2..], &[Task::Insert, Task::Bring, Task::Lift, Task::Reach, Task::MoveObject]);
}

#[test]
fn handcrafted_lists_of_the_small_main_tasks_follow_the_stack_pattern() {
    use Task::*;
    // Written as task names, so a change of the task lists' order cannot pass unnoticed.
    let named = |main: Task| -> Vec<Vec<Task>> {
        let tasks = task_list(main);
        handcrafted_lists(main).unwrap().iter().map(|list| list.iter().map(|&i| tasks[i]).collect()).collect()
    };
    let cycle = |stages: &[Task]| -> Vec<Task> { stages.iter().copied().cycle().take(8).collect() };
    assert_eq!(named(Lift), [cycle(&[Reach, Lift, OpenGripper]), cycle(&[Lift, OpenGripper]), cycle(&[MoveObject, Lift, OpenGripper])]);
    assert_eq!(named(Reach), [cycle(&[Reach, OpenGripper]), cycle(&[Lift, Reach, OpenGripper]), cycle(&[MoveObject, Reach, OpenGripper])]);
    assert_eq!(
        named(MoveObject),
        [cycle(&[Reach, Lift, MoveObject, OpenGripper]), cycle(&[Lift, MoveObject, OpenGripper]), cycle(&[MoveObject, OpenGripper])]
    );
    // The reference's Stack lists read the same way.
    assert_eq!(named(Stack)[0], cycle(&[Reach, Lift, Stack, OpenGripper]));
    // Every main task a run may name has lists now; an auxiliary task still has none, and the
    // conditional scheduler's tables stay the reference's four, as its error says.
    for main in MAIN_TASKS {
        let scheduler = AnyScheduler::new(SchedulerKind::WeightedRandomHandcrafted, main).unwrap();
        assert_eq!(scheduler.kind(), SchedulerKind::WeightedRandomHandcrafted);
    }
    let err = AnyScheduler::new(SchedulerKind::WeightedRandomHandcrafted, OpenGripper).unwrap_err();
    assert!(matches!(err, SchedulerError::UnsupportedMainTask { kind: "wrs_hc", .. }), "{err}");
    assert!(err.to_string().contains("every main task"), "{err}");
    let err = AnyScheduler::new(SchedulerKind::Conditional, Lift).unwrap_err();
    assert!(err.to_string().contains("main task lift; it supports stack, unstack_stack, bring and insert"), "{err}");
}

#[test]
fn handcrafted_episodes_follow_one_list_for_all_eight_decisions() {
    let mut scheduler = WeightedRandomHandcrafted::new(Task::Insert).unwrap();
    let lists = scheduler.lists().to_vec();
    let mut r = rng(11);
    let episodes = 14_000;
    let mut per_list = vec![0u64; lists.len()];
    for _ in 0..episodes {
        scheduler.begin_episode();
        let first = scheduler.choose(&mut r).unwrap();
        assert!((first.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let mut chosen = vec![first.index];
        for _ in 1..DECISIONS_PER_EPISODE {
            let d = scheduler.choose(&mut r).unwrap();
            if scheduler.following().is_some() {
                // Following a list: the decision is certain.
                assert_eq!(d.probabilities[d.index], 1.0);
            }
            chosen.push(d.index);
        }
        if let Some(list) = scheduler.following() {
            assert_eq!(chosen, lists[list].to_vec(), "a followed list is followed exactly");
            per_list[list] += 1;
        }
        assert!(scheduler.choose(&mut r).is_err(), "a ninth decision is refused");
    }
    // About half the episodes follow a list (binomial sd 0.0042 of the share), uniformly.
    let followed: u64 = per_list.iter().sum();
    let share = followed as f64 / episodes as f64;
    assert!((share - 0.5).abs() < 0.02, "handcrafted share {share}");
    let uniform = vec![1.0 / lists.len() as f64; lists.len()];
    let stat = chi_square(&per_list, &uniform);
    assert!(stat < 22.5, "chi-square {stat} (6 dof, 0.999 quantile 22.5) for {per_list:?}");
}

#[test]
fn handcrafted_first_decision_is_the_stated_mixture() {
    let scheduler = WeightedRandomHandcrafted::new(Task::Stack).unwrap();
    // Lists start with 4, 4, 3, 2, 5: 0.5·(count/5) plus 0.5 × the weighted random distribution.
    let expected = [0.05, 0.05, 0.25 + 0.1, 0.05 + 0.1, 0.05 + 0.2, 0.05 + 0.1];
    let p = scheduler.first_decision_probabilities();
    for (a, b) in p.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{p:?}");
    }
    // And the sampled first choices have that distribution.
    let mut scheduler = scheduler;
    let mut r = rng(5);
    let mut counts = vec![0u64; 6];
    for _ in 0..30_000 {
        scheduler.begin_episode();
        counts[scheduler.choose(&mut r).unwrap().index] += 1;
    }
    let stat = chi_square(&counts, &expected);
    assert!(stat < 20.5, "chi-square {stat} for {counts:?}");
}

#[test]
fn learned_temperature_schedule_reaches_the_floor_after_16374_decisions() {
    let mut scheduler = Learned::new(task_list(Task::Stack), LearnedParams::default()).unwrap();
    let mut r = rng(1);
    assert_eq!(scheduler.temperature(), 360.0);
    scheduler.begin_episode();
    scheduler.choose(&mut r).unwrap();
    assert_eq!(scheduler.temperature(), 360.0 * 0.9995);
    let mut decisions = 1;
    while scheduler.temperature() > 0.1 {
        if scheduler.history().len() == DECISIONS_PER_EPISODE {
            scheduler.begin_episode();
        }
        scheduler.choose(&mut r).unwrap();
        decisions += 1;
    }
    // ln(0.1/360)/ln(0.9995) = 16373.28: the 16374th decision lands on the floor (≈ 2.05k episodes).
    assert_eq!(decisions, 16374);
    assert_eq!(scheduler.temperature(), 0.1);
    scheduler.begin_episode();
    scheduler.choose(&mut r).unwrap();
    assert_eq!(scheduler.temperature(), 0.1, "the floor holds");
}

#[test]
fn learned_choice_is_boltzmann_over_the_history_row() {
    let params = LearnedParams { initial_temperature: 2.0, temperature_decay: 1.0, min_temperature: 0.1, ..Default::default() };
    let mut scheduler = Learned::new(task_list(Task::Stack), params).unwrap();
    // One episode choosing [a0, a1] with hand-set returns gives the first row a known value.
    let mut r = rng(3);
    scheduler.begin_episode();
    let first = scheduler.choose(&mut r).unwrap();
    assert!(first.probabilities.iter().all(|&p| (p - 1.0 / 6.0).abs() < 1e-15), "all-zero Q is uniform");
    let mut rewards = vec![0.0f32; 45];
    rewards[0] = 5.0;
    scheduler.end_episode(&rewards).unwrap();
    let q = scheduler.q_values(&[]);
    assert_eq!(q[first.index], 0.6 * 5.0);
    scheduler.begin_episode();
    let d = scheduler.choose(&mut r).unwrap();
    let z = 5.0 + (3.0f64 / 2.0).exp();
    for (i, &p) in d.probabilities.iter().enumerate() {
        let expected = if i == first.index { (3.0f64 / 2.0).exp() / z } else { 1.0 / z };
        assert!((p - expected).abs() < 1e-12, "task {i}: {p} vs {expected}");
    }
    assert_eq!(scheduler.greedy(&[]), first.index);
}

#[test]
fn learned_q_table_update_on_a_hand_computed_episode() {
    let mut scheduler = Learned::new(task_list(Task::Stack), LearnedParams::default()).unwrap();
    let mut r = rng(9);
    // 100 steps: decisions at steps 0, 45 and 90. Rewards: 1 at step 50 and 2 at step 99.
    let mut rewards = vec![0.0f32; 100];
    rewards[50] = 1.0;
    rewards[99] = 2.0;
    let g0 = 0.99f64.powi(50) + 2.0 * 0.99f64.powi(99);
    let g1 = 0.99f64.powi(5) + 2.0 * 0.99f64.powi(54);
    let g2 = 2.0 * 0.99f64.powi(9);
    scheduler.begin_episode();
    let chosen: Vec<usize> = (0..3).map(|_| scheduler.choose(&mut r).unwrap().index).collect();
    scheduler.end_episode(&rewards).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(scheduler.q_values(&[])[chosen[0]], 0.6 * g0));
    assert!(close(scheduler.q_values(&chosen[..1])[chosen[1]], 0.6 * g1));
    assert!(close(scheduler.q_values(&chosen[..2])[chosen[2]], 0.6 * g2));
    assert_eq!(scheduler.updated_entries(), 3);
    // Keys are the previous choices padded with −1 to length 7.
    assert_eq!(Learned::key(&chosen[..2]), [chosen[0] as i32, chosen[1] as i32, -1, -1, -1, -1, -1]);
    // Other tasks' entries of those rows stay 0.
    let row0 = scheduler.q_values(&[]);
    assert_eq!(row0.iter().filter(|&&v| v == 0.0).count(), 5);
    // A second update of the same first choice with return 0: Q ← 0.4·Q.
    scheduler.begin_episode();
    let mut again = scheduler.choose(&mut r).unwrap().index;
    while again != chosen[0] {
        scheduler.begin_episode();
        again = scheduler.choose(&mut r).unwrap().index;
    }
    scheduler.end_episode(&[0.0; 10]).unwrap();
    assert!(close(scheduler.q_values(&[])[chosen[0]], 0.4 * 0.6 * g0));
}

#[test]
fn learned_refuses_rewards_that_miss_a_decision() {
    let mut scheduler = Learned::new(task_list(Task::Stack), LearnedParams::default()).unwrap();
    let mut r = rng(2);
    scheduler.begin_episode();
    scheduler.choose(&mut r).unwrap();
    scheduler.choose(&mut r).unwrap();
    // The second decision is at step 45: 45 rewards do not reach it.
    assert_eq!(scheduler.end_episode(&[0.0; 45]), Err(SchedulerError::MissingRewards { decisions: 2, steps: 45 }));
    assert!(scheduler.end_episode(&[0.0; 46]).is_ok());
    assert!(matches!(
        Learned::new(task_list(Task::Stack), LearnedParams { tau: 1.5, ..Default::default() }),
        Err(SchedulerError::InvalidParameter(_))
    ));
}

#[test]
fn conditional_tables_match_the_reference() {
    let close = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
    let s = 1.0 / 6.0;
    let f = 1.0 / 15.0;
    for main in [Task::Stack, Task::Bring] {
        let c = ConditionalWeighted::new(main).unwrap();
        assert_eq!(c.tasks(), task_list(main).as_slice());
        let base = [0.0, 0.0, 0.5, s, s, s];
        assert!(close(c.reset_probabilities(), &base));
        for prev in [0, 1, 5] {
            assert!(close(c.conditional(prev), &base));
        }
        assert!(close(c.conditional(2), &[0.4, 0.0, 0.4, f, f, f]));
        assert!(close(c.conditional(3), &[0.0, 0.0, 0.5, 0.25, 0.0, 0.25]));
        assert!(close(c.conditional(4), &[0.0, 0.125, 0.5, 0.125, 0.125, 0.125]));
    }
    let c = ConditionalWeighted::new(Task::Insert).unwrap();
    let base = [0.0, 0.0, 0.5, 0.125, 0.125, 0.125, 0.125];
    assert!(close(c.reset_probabilities(), &base));
    for prev in [0, 1, 6] {
        assert!(close(c.conditional(prev), &base));
    }
    assert!(close(c.conditional(2), &[0.4, 0.0, 0.4, 0.05, 0.05, 0.05, 0.05]));
    assert!(close(c.conditional(3), &[0.0, 0.0, 0.8, 0.05, 0.05, 0.05, 0.05]));
    assert!(close(c.conditional(4), &[0.0, 0.0, 0.5, s, s, 0.0, s]));
    assert!(close(c.conditional(5), &[0.0, 0.1, 0.5, 0.1, 0.1, 0.1, 0.1]));
    let c = ConditionalWeighted::new(Task::UnstackStack).unwrap();
    assert_eq!(c.tasks()[3], Task::Unstack, "the unstack_stack table indexes the expert's seven tasks");
    assert!(close(c.reset_probabilities(), &[0.0, 0.0, 0.35, 0.35, 0.1, 0.1, 0.1]));
    assert!(close(c.conditional(2), &[0.4, 0.0, 0.4, 0.0, f, f, f]));
    assert!(close(c.conditional(3), &[0.0, 0.0, 0.5, 0.2, 0.1, 0.1, 0.1]));
    assert!(close(c.conditional(4), &[0.0, 0.0, 0.5, 0.0, 0.25, 0.0, 0.25]));
    assert!(close(c.conditional(5), &[0.0, 0.125, 0.5, 0.0, 0.125, 0.125, 0.125]));
    for prev in [0, 1, 6] {
        assert!(close(c.conditional(prev), &[0.0, 0.0, 0.5, 0.0, s, s, s]));
    }
    for main in [Task::Stack, Task::Bring, Task::Insert, Task::UnstackStack] {
        let c = ConditionalWeighted::new(main).unwrap();
        assert!((c.reset_probabilities().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for prev in 0..c.tasks().len() {
            assert!((c.conditional(prev).iter().sum::<f64>() - 1.0).abs() < 1e-12, "{main} row {prev}");
        }
    }
    assert!(ConditionalWeighted::new(Task::Reach).is_err());
}

#[test]
fn conditional_choices_follow_the_previous_task_row() {
    let mut c = ConditionalWeighted::new(Task::Stack).unwrap();
    let mut r = rng(4);
    // Transition counts previous → next over many episodes.
    let mut after_lift = vec![0u64; 6];
    let mut first = [0u64; 6];
    for _ in 0..6000 {
        c.begin_episode();
        let mut prev = c.choose(&mut r).unwrap().index;
        first[prev] += 1;
        for _ in 1..DECISIONS_PER_EPISODE {
            let d = c.choose(&mut r).unwrap();
            assert!(c.conditional(prev)[d.index] > 0.0, "impossible transition {prev} → {}", d.index);
            assert_eq!(d.probabilities, c.conditional(prev));
            if prev == 3 {
                after_lift[d.index] += 1;
            }
            prev = d.index;
        }
    }
    assert_eq!(first[0] + first[1], 0, "never Open or Close first");
    let stat = chi_square(&after_lift, c.conditional(3));
    assert!(stat < 13.9, "chi-square {stat} (2 dof, 0.999 quantile 13.8) for {after_lift:?}");
}

#[test]
fn fixed_always_picks_the_main_task() {
    let mut s = AnyScheduler::new(SchedulerKind::Fixed, Task::Bring).unwrap();
    let mut r = rng(0);
    s.begin_episode();
    for _ in 0..DECISIONS_PER_EPISODE {
        let d = s.choose(&mut r).unwrap();
        assert_eq!(s.tasks()[d.index], Task::Bring);
        assert_eq!(d.probabilities, vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    }
    assert_eq!(s.choose(&mut r), Err(SchedulerError::TooManyDecisions { decision: 8, max: 8 }));
}

#[test]
fn recycle_cycles_tasks_in_blocks_of_episodes() {
    let mut s = Recycle::new(task_list(Task::Stack)[..3].to_vec(), 2).unwrap();
    let mut r = rng(0);
    let mut per_episode = Vec::new();
    for _ in 0..8 {
        s.begin_episode();
        let first = s.choose(&mut r).unwrap().index;
        for _ in 1..5 {
            assert_eq!(s.choose(&mut r).unwrap().index, first, "one task for the whole episode");
        }
        s.end_episode(&[]).unwrap();
        per_episode.push(first);
    }
    assert_eq!(per_episode, vec![0, 0, 1, 1, 2, 2, 0, 0]);
    assert!(Recycle::new(task_list(Task::Stack), 0).is_err());
    let reference = AnyScheduler::new(SchedulerKind::Recycle, Task::Stack).unwrap();
    let AnyScheduler::Recycle(reference) = reference else { panic!("recycle") };
    assert_eq!(reference.block(), 50);
}

#[test]
fn json_state_resumes_exactly() {
    for kind in SchedulerKind::ALL {
        let mut straight = AnyScheduler::new(kind, Task::Insert).unwrap();
        let mut r = rng(21);
        let rewards: Vec<f32> = (0..360).map(|t| (t as f32 * 0.37).sin()).collect();
        let run = |s: &mut AnyScheduler, r: &mut ChaCha8Rng, episodes: usize| -> Vec<usize> {
            let mut out = Vec::new();
            for _ in 0..episodes {
                s.begin_episode();
                for _ in 0..DECISIONS_PER_EPISODE {
                    out.push(s.choose(r).unwrap().index);
                }
                s.end_episode(&rewards).unwrap();
            }
            out
        };
        run(&mut straight, &mut r, 30);
        let json = straight.to_json();
        let mut resumed = AnyScheduler::from_json(&json).unwrap();
        assert_eq!(resumed, straight, "{kind}: state round-trips through JSON");
        let mut r2 = r.clone();
        assert_eq!(run(&mut straight, &mut r, 30), run(&mut resumed, &mut r2, 30), "{kind}");
        assert_eq!(resumed.to_json(), straight.to_json());
    }
    assert!(AnyScheduler::from_json("{\"kind\":\"wrs\",\"tasks\":[\"stak\"]}").is_err());
    // A hand-edited recycle state with a zero block would divide by zero later: refused here.
    let recycle = AnyScheduler::new(SchedulerKind::Recycle, Task::Stack).unwrap().to_json();
    let block = format!("\"block\":{RECYCLE_BLOCK_EPISODES}");
    assert!(recycle.contains(&block), "{recycle}");
    let zero_block = recycle.replace(&block, "\"block\":0");
    let err = AnyScheduler::from_json(&zero_block).expect_err("a zero block is refused");
    assert!(err.to_string().contains("block of 0"), "{err}");
}
