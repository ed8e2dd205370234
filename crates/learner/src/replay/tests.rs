use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 59-D observation whose first value identifies it.
fn obs(id: f32) -> Vec<f32> {
    let mut o = vec![0.0; OBS_DIM];
    o[0] = id;
    o[58] = -id;
    o
}

fn action(id: f32) -> [f32; 4] {
    [id, id + 0.25, -id, 0.5]
}

/// Pushes an episode of `len` transitions whose observations are `start, start+1, …`.
fn push_episode(buffer: &mut ReplayBuffer, stream: u32, start: f32, len: usize) {
    for t in 0..len {
        let s = start + t as f32;
        buffer.push_from(stream, &obs(s), &action(s), &obs(s + 1.0)).unwrap();
    }
}

#[test]
fn chained_transitions_store_each_observation_once() {
    let mut b = ReplayBuffer::new(1000).unwrap();
    push_episode(&mut b, 0, 0.0, 360);
    assert_eq!(b.len(), 360);
    assert_eq!(b.stored_rows(), 361, "an episode of L steps stores L + 1 rows");
    for i in 0..360 {
        assert_eq!(b.obs(i)[0], i as f32);
        assert_eq!(b.obs(i)[58], -(i as f32));
        assert_eq!(b.obs(i)[59], 0.0, "absorbing flag appended");
        assert_eq!(b.next_obs(i)[0], i as f32 + 1.0);
        assert_eq!(b.action(i), &action(i as f32));
    }
    // 264.67 bytes per transition at L = 360, as documented.
    let per_transition = b.used_bytes() as f64 / b.len() as f64;
    let documented = 16.0 + 8.0 + 240.0 * 361.0 / 360.0;
    assert!((per_transition - documented).abs() < 1e-9, "{per_transition}");
    assert!((per_transition - 264.67).abs() < 0.01);
    // A new episode (a reset elsewhere) starts a new chain.
    push_episode(&mut b, 0, 1000.0, 90);
    assert_eq!(b.stored_rows(), 361 + 91);
    // 266.67 bytes per transition for the 90-step expert episodes.
    let mut short = ReplayBuffer::new(1000).unwrap();
    push_episode(&mut short, 0, 0.0, 90);
    let per_transition_90 = short.used_bytes() as f64 / 90.0;
    assert!((per_transition_90 - 266.67).abs() < 0.01, "{per_transition_90}");
}

#[test]
fn interleaved_environments_chain_per_stream() {
    let mut b = ReplayBuffer::new(1000).unwrap();
    for t in 0..10 {
        for env in 0..3u32 {
            let s = env as f32 * 100.0 + t as f32;
            b.push_from(env, &obs(s), &action(s), &obs(s + 1.0)).unwrap();
        }
    }
    assert_eq!(b.len(), 30);
    assert_eq!(b.stored_rows(), 33, "three chains of 10 transitions");
    for i in 0..30 {
        assert_eq!(b.next_obs(i)[0], b.obs(i)[0] + 1.0);
    }
    // end_episode breaks a chain even when the next s equals the last s'.
    b.end_episode(0);
    b.push_from(0, &obs(10.0), &action(0.0), &obs(11.0)).unwrap();
    assert_eq!(b.stored_rows(), 35);
}

#[test]
fn sixty_wide_rows_keep_their_absorbing_flag_and_bad_widths_are_errors() {
    let mut b = ReplayBuffer::new(2).unwrap();
    let mut row = vec![0.5f32; ROW_DIM];
    row[59] = 1.0;
    b.push(&row, &[0.0; 4], &row).unwrap();
    assert_eq!(b.obs(0)[59], 1.0);
    assert!(matches!(b.push(&[0.0; 58], &[0.0; 4], &row), Err(ReplayError::WrongWidth { what: "observation", got: 58, .. })));
    assert!(matches!(b.push(&row, &[0.0; 3], &row), Err(ReplayError::WrongWidth { what: "action", .. })));
    assert!(matches!(b.push(&row, &[0.0; 4], &[0.0; 61]), Err(ReplayError::WrongWidth { what: "next observation", .. })));
    b.push(&row, &[0.0; 4], &row).unwrap();
    assert_eq!(b.push(&row, &[0.0; 4], &row), Err(ReplayError::Full { capacity: 2 }));
    assert!(ReplayBuffer::new(0).is_err());
}

#[test]
fn storage_grows_in_blocks_without_copying_or_waste() {
    let mut b = ReplayBuffer::new(REFERENCE_CAPACITY).unwrap();
    assert_eq!(b.allocated_bytes(), 0, "nothing preallocated for the 4 M capacity");
    // 200 000 transitions in 360-step episodes: three blocks of rows.
    let episodes = 200_000 / 360 + 1;
    for e in 0..episodes {
        push_episode(&mut b, 0, (e * 1000) as f32, 360);
    }
    let used = b.used_bytes() as f64;
    let allocated = b.allocated_bytes() as f64;
    assert!(allocated >= used);
    // Slack is at most one block of rows and one of actions and indices (15.7 + 1.6 MB).
    let block_slack = (BLOCK_ROWS * (ROW_DIM * 4 + ACTION_DIM * 4 + 8)) as f64;
    assert!(allocated - used <= block_slack, "allocated {allocated} used {used}");
    // Spot-check rows across block boundaries.
    for i in [0, BLOCK_ROWS - 1, BLOCK_ROWS, BLOCK_ROWS + 1, b.len() - 1] {
        assert_eq!(b.next_obs(i)[0], b.obs(i)[0] + 1.0, "transition {i}");
    }
}

#[test]
fn end_indices_follow_the_reference_rule() {
    // Three stored trajectories of 3, 2 and 4 transitions.
    let mut b = ReplayBuffer::new(100).unwrap();
    push_episode(&mut b, 0, 0.0, 3);
    push_episode(&mut b, 0, 10.0, 2);
    push_episode(&mut b, 0, 20.0, 4);
    let e = ExpertBuffer::new(b);
    assert_eq!(e.ends(), &[2, 4], "last transitions of the first two trajectories");
    // The final buffer index (8) is not an end: the reference counts it among the others.
    assert_eq!(e.others(), &[0, 1, 3, 5, 6, 7, 8]);
}

/// A TaskBuffer as `lfgp_bags::read_expert_buffers` makes it: two runs of 3 and 2 transitions.
fn task_buffer() -> TaskBuffer {
    let mut t = TaskBuffer::default();
    for (start, len) in [(0.0f32, 3), (50.0, 2)] {
        for k in 0..len {
            let s = start + k as f32;
            t.observations.extend(obs(s));
            t.actions.extend(action(s));
            t.next_observations.extend(obs(s + 1.0));
            t.is_final.push(k + 1 == len);
        }
    }
    t
}

#[test]
fn expert_buffers_from_bag_data() {
    let t = task_buffer();
    let e = ExpertBuffer::from_task_buffer(&t).unwrap();
    assert_eq!(e.len(), 5);
    assert_eq!(e.buffer().stored_rows(), 7);
    // The reference rule agrees with the bag reader's finals except for the last index.
    assert_eq!(e.ends(), &[2]);
    assert_eq!(t.final_indices(), vec![2, 4]);
    for i in 0..5 {
        assert_eq!(&e.buffer().obs(i)[..OBS_DIM], t.observation(i));
        assert_eq!(&e.buffer().next_obs(i)[..OBS_DIM], t.next_observation(i));
        assert_eq!(e.buffer().action(i), t.action(i));
    }
    let mut data = ExpertData::default();
    data.tasks.insert("stack".into(), t.clone());
    data.tasks.insert("lift".into(), t);
    let buffers = ExpertBuffers::from_expert_data(&data, &["lift", "stack"]).unwrap();
    assert_eq!(buffers.tasks(), 2);
    assert_eq!(buffers.transitions(), 10);
    let err = ExpertBuffers::from_expert_data(&data, &["stack", "reach"]).unwrap_err();
    assert_eq!(err, ReplayError::MissingTask { task: "reach".into(), available: "lift, stack".into() });
    assert!(err.to_string().contains("reach"));
}

#[test]
fn uniform_sampling_is_uniform_with_replacement_and_seeded() {
    let mut b = ReplayBuffer::new(100).unwrap();
    push_episode(&mut b, 0, 0.0, 10);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut batch = Batch::default();
    b.sample_uniform(50_000, &mut rng, &mut batch).unwrap();
    assert_eq!(batch.len(), 50_000);
    assert_eq!(batch.obs.len(), 50_000 * ROW_DIM);
    assert_eq!(batch.next_obs.len(), 50_000 * ROW_DIM);
    let mut counts = [0u64; 10];
    for r in 0..batch.len() {
        let id = batch.obs[r * ROW_DIM] as usize;
        counts[id] += 1;
        // Rows stay consistent: a, s' belong to the same transition as s.
        assert_eq!(batch.actions[r * ACTION_DIM], id as f32);
        assert_eq!(batch.next_obs[r * ROW_DIM], id as f32 + 1.0);
    }
    let chi: f64 = counts.iter().map(|&c| (c as f64 - 5000.0).powi(2) / 5000.0).sum();
    assert!(chi < 27.9, "chi-square {chi} (9 dof, 0.999 quantile 27.9): {counts:?}");
    // Same seed, same batch.
    let mut again = Batch::default();
    b.sample_uniform(50_000, &mut ChaCha8Rng::seed_from_u64(3), &mut again).unwrap();
    assert_eq!(again, batch);
    let empty = ReplayBuffer::new(10).unwrap();
    assert!(matches!(empty.sample_uniform(1, &mut rng, &mut batch), Err(ReplayError::Empty(_))));
}

#[test]
fn discriminator_expert_batch_takes_243_ends_and_13_others() {
    // Trajectories of 4 transitions: ends are 3, 7, 11, …; the final index is an "other".
    let mut b = ReplayBuffer::new(1000).unwrap();
    for k in 0..20 {
        push_episode(&mut b, 0, (k * 100) as f32, 4);
    }
    let e = ExpertBuffer::new(b);
    assert_eq!(e.ends().len(), 19);
    assert_eq!(e.others().len(), 61);
    assert_eq!(*e.others().last().unwrap(), 79);
    assert_eq!((FINAL_SAMPLE_PROPORTION * BATCH_SIZE as f64) as usize, 243);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut seen_final_index = false;
    for _ in 0..200 {
        let mut batch = Batch::default();
        e.sample_final_biased(BATCH_SIZE, FINAL_SAMPLE_PROPORTION, &mut rng, &mut batch).unwrap();
        assert_eq!(batch.len(), 256);
        let is_end = |r: usize| {
            let step = batch.obs[r * ROW_DIM] as usize % 100;
            let trajectory = batch.obs[r * ROW_DIM] as usize / 100;
            step == 3 && trajectory < 19
        };
        assert!((0..243).all(&is_end), "the first 243 rows are ends");
        assert!((243..256).all(|r| !is_end(r)), "the last 13 are others");
        seen_final_index |= (243..256).any(|r| batch.obs[r * ROW_DIM] == 1903.0);
    }
    assert!(seen_final_index, "the final buffer index is drawn among the others");
    // Every task, 256 rows each, for the multitask discriminator.
    let buffers = ExpertBuffers::new(vec![e.clone(), e.clone(), e]).unwrap();
    let mut batch = Batch::default();
    buffers.sample_discriminator_batch(BATCH_SIZE, FINAL_SAMPLE_PROPORTION, &mut rng, &mut batch).unwrap();
    assert_eq!(batch.len(), 3 * 256);
}

#[test]
fn a_single_trajectory_expert_buffer_samples_from_others() {
    let mut b = ReplayBuffer::new(100).unwrap();
    push_episode(&mut b, 0, 0.0, 5);
    let e = ExpertBuffer::new(b);
    assert!(e.ends().is_empty());
    let mut batch = Batch::default();
    e.sample_final_biased(256, 0.95, &mut ChaCha8Rng::seed_from_u64(1), &mut batch).unwrap();
    assert_eq!(batch.len(), 256);
}

#[test]
fn expert_share_schedule_matches_the_reference() {
    let mut mix = ExpertMix::default();
    assert_eq!(mix.next_expert_rows(256), 25, "0.1 × 0.99999 × 256 = 25.6 at the first update");
    assert_eq!(split_expert_rows(25, 6, 2).unwrap(), vec![4, 4, 5, 4, 4, 4]);
    assert_eq!(split_expert_rows(25, 7, 2).unwrap(), vec![3, 3, 7, 3, 3, 3, 3]);
    assert_eq!(split_expert_rows(5, 6, 2).unwrap(), vec![0, 0, 5, 0, 0, 0]);
    assert!(split_expert_rows(5, 2, 2).is_err());
    // Below 25 after about 2.4k updates, 0 after about 324k.
    let mut updates = 1u64;
    let mut below_25 = None;
    let mut zero = None;
    while zero.is_none() {
        let n = mix.next_expert_rows(256);
        updates += 1;
        if n < 25 && below_25.is_none() {
            below_25 = Some(updates);
        }
        if n == 0 {
            zero = Some(updates);
        }
    }
    let (below_25, zero) = (below_25.unwrap(), zero.unwrap());
    assert!((2300..2500).contains(&below_25), "{below_25}");
    assert!((323_000..326_000).contains(&zero), "{zero}");
    // The rate is checkpointable state.
    let json = serde_json::to_string(&mix).unwrap();
    assert_eq!(serde_json::from_str::<ExpertMix>(&json).unwrap(), mix);
}

#[test]
fn sac_batch_puts_expert_rows_first_split_by_task() {
    let mut agent = ReplayBuffer::new(1000).unwrap();
    push_episode(&mut agent, 0, 0.0, 100);
    // Expert task t's observations are 10 000·(t + 1) + step.
    let experts = ExpertBuffers::new(
        (0..6)
            .map(|t| {
                let mut b = ReplayBuffer::new(100).unwrap();
                push_episode(&mut b, 0, 10_000.0 * (t + 1) as f32, 20);
                ExpertBuffer::new(b)
            })
            .collect(),
    )
    .unwrap();
    let mut mix = ExpertMix::default();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut batch = Batch::default();
    let info = sample_sac_batch(&agent, &experts, 2, &mut mix, BATCH_SIZE, &mut rng, &mut batch).unwrap();
    assert_eq!(info, SacBatchInfo { expert_rows: vec![4, 4, 5, 4, 4, 4], agent_rows: 231 });
    assert_eq!(batch.len(), 256);
    let source = |r: usize| (batch.obs[r * ROW_DIM] / 10_000.0) as usize; // 0 = agent, t + 1 = expert t
    let sources: Vec<usize> = (0..256).map(source).collect();
    let mut expected = Vec::new();
    for (t, &n) in info.expert_rows.iter().enumerate() {
        expected.extend(std::iter::repeat_n(t + 1, n));
    }
    expected.extend(std::iter::repeat_n(0, 231));
    assert_eq!(sources, expected);
    // The rate decays before every update.
    assert_eq!(mix.rate, 0.1 * 0.99999);
    // Resuming with the same RNG and mix gives the same batch.
    let mut rng2 = rng.clone();
    let mut mix2 = mix;
    let mut a = Batch::default();
    let mut b = Batch::default();
    sample_sac_batch(&agent, &experts, 2, &mut mix, BATCH_SIZE, &mut rng, &mut a).unwrap();
    sample_sac_batch(&agent, &experts, 2, &mut mix2, BATCH_SIZE, &mut rng2, &mut b).unwrap();
    assert_eq!(a, b);
}

#[test]
fn saved_buffers_load_back_bit_for_bit_and_keep_chaining() {
    let dir_scratch = lfgp_test_support::scratch("replay-save");
    let dir = dir_scratch.path().to_path_buf();
    let path = dir.join("replay.bin");
    let mut b = ReplayBuffer::new(10_000).unwrap();
    for env in 0..2u32 {
        push_episode(&mut b, env, env as f32 * 1000.0 + 0.1, 300);
    }
    b.save(&path).unwrap();
    let loaded = ReplayBuffer::load(&path).unwrap();
    assert_eq!((loaded.len(), loaded.stored_rows(), loaded.capacity()), (b.len(), b.stored_rows(), b.capacity()));
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for i in 0..b.len() {
        assert_eq!(bits(loaded.obs(i)), bits(b.obs(i)));
        assert_eq!(bits(loaded.action(i)), bits(b.action(i)));
        assert_eq!(bits(loaded.next_obs(i)), bits(b.next_obs(i)));
    }
    // Stream 1 continues its chain after the load.
    let mut loaded = loaded;
    let s = 1000.0 + 0.1 + 300.0;
    loaded.push_from(1, &obs(s), &action(s), &obs(s + 1.0)).unwrap();
    assert_eq!(loaded.stored_rows(), b.stored_rows() + 1);
    // Junk and truncated files are errors, not panics.
    std::fs::write(&path, b"not a buffer").unwrap();
    assert!(matches!(ReplayBuffer::load(&path), Err(ReplayError::Io { .. })));
    b.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(ReplayBuffer::load(&path), Err(ReplayError::Io { .. })));
}
