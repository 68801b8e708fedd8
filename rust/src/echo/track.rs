//! The bottom tracked across pings: a Viterbi path through each ping's
//! candidates and a "no bottom" state.
//!
//! The specification is `nimscore.reference.track` (its docstring); the two
//! agree exactly, because they add the same numbers in the same order and
//! break ties the same way.
//!
//! # The model
//!
//! A batch holds `n` pings in the order taken. Ping `i` has `K_i` candidates
//! (`position_m[offsets[i]..offsets[i + 1]]`, possibly none), each with an
//! emission cost (`cost`, dB-like, any sign: negative is better than no
//! bottom), and one more state, "no bottom", with its own emission cost
//! (`no_bottom_cost[i]`). Its states, in this order, are the candidates
//! `0..K_i` and then no bottom (`K_i`). Moving from a state `a` of ping
//! `i - 1` to a state `b` of ping `i` costs:
//!
//! - candidate to candidate: `min(jump_db_per_m * |pos_b - pos_a|, 2 * switch_db)`;
//! - candidate to no bottom, or back: `switch_db`;
//! - no bottom to no bottom: 0.
//!
//! The path chosen is the one of least total cost (emissions plus moves).
//!
//! A cloud, a fish or a spike that comes and goes loses to a bed that stays:
//! to take it for one ping the path either leaves the bed and comes back
//! (two jumps), or, among no-bottom pings, enters and leaves it (`2 *
//! switch_db`). So an echo seen in one ping only is kept only if it is
//! better than the alternative by at least that much.
//!
//! A step that persists (a wall, a drop-off, the head moved) is followed: one
//! jump is paid once, and is never more than `2 * switch_db`, what a detour
//! through one no-bottom ping would cost anyway. Without that cap a step of
//! many metres would cost more than any number of pings of the new bed
//! could repay, and the path would cling to the old depth (or to no bottom)
//! forever. A one-ping step is not followed: it pays two jumps for one ping.
//!
//! # The recursion and the decisions
//!
//! `D[0][b] = e[0][b]`; `D[i][b] = (min over a of (D[i-1][a] + t(a, b))) +
//! e[i][b]`, the minimum scanned in state order and replaced only on a
//! strictly smaller value (ties go to the first state); the backpointer of
//! `b` is that `a`. The best end state at ping `j` is the first state of
//! least `D[j]`.
//!
//! - Whole sequence (`lag = None`, the files case): the path backtracked from
//!   the best end state of the last ping.
//! - Fixed lag `L` (the live loop): ping `i`'s state is the one on the path
//!   backtracked from the best end state of ping `j = min(i + L, n - 1)`, so
//!   it depends on pings `0..=j` only. `L = 0` is a causal filter; `L >= n -
//!   1` is the whole sequence.
//!
//! The forward pass costs `O(sum K_{i-1} K_i)` and keeps one backpointer per
//! state; the decisions cost `O(n min(L, n))`.

use crate::error::{check_finite, check_len, check_non_negative, CoreError, Result};

/// Checks the inputs of [`track`]; returns the number of pings.
fn check(
    offsets: &[usize],
    position_m: &[f64],
    cost: &[f64],
    no_bottom_cost: &[f64],
    jump_db_per_m: f64,
    switch_db: f64,
) -> Result<usize> {
    check_len("offsets", offsets.len(), 1)?;
    if offsets[0] != 0 {
        return Err(CoreError::range(
            "offsets",
            format!("must start at 0, got {}", offsets[0]),
        ));
    }
    if let Some(i) = offsets.windows(2).position(|w| w[1] < w[0]) {
        return Err(CoreError::range(
            "offsets",
            format!(
                "must be non-decreasing, offsets[{}] = {} < offsets[{i}] = {}",
                i + 1,
                offsets[i + 1],
                offsets[i]
            ),
        ));
    }
    let n = offsets.len() - 1;
    if offsets[n] != position_m.len() {
        return Err(CoreError::range(
            "offsets",
            format!(
                "must end at len(position_m) = {}, got {}",
                position_m.len(),
                offsets[n]
            ),
        ));
    }
    if cost.len() != position_m.len() {
        return Err(CoreError::Length {
            arg: "cost",
            expected: position_m.len(),
            got: cost.len(),
        });
    }
    if no_bottom_cost.len() != n {
        return Err(CoreError::Length {
            arg: "no_bottom_cost",
            expected: n,
            got: no_bottom_cost.len(),
        });
    }
    check_finite("position_m", position_m)?;
    check_finite("cost", cost)?;
    check_finite("no_bottom_cost", no_bottom_cost)?;
    check_non_negative("jump_db_per_m", jump_db_per_m)?;
    check_non_negative("switch_db", switch_db)?;
    Ok(n)
}

/// The tracked bottom of a batch of pings (see the module docs): for each
/// ping, the chosen candidate's index within the ping (`0..K_i`), or -1 for
/// no bottom, written into `out` (cleared first). `lag = None` decides on the
/// whole batch, `Some(L)` decides ping `i` on pings `0..=min(i + L, n - 1)`.
///
/// Every bad input is a [`CoreError`] naming the argument: `offsets` empty,
/// not starting at 0, decreasing or not ending at `position_m.len()`; `cost`
/// not of `position_m`'s length; `no_bottom_cost` not one per ping; a
/// non-finite value; `jump_db_per_m` or `switch_db` negative or not finite.
#[allow(clippy::too_many_arguments)]
pub fn track(
    offsets: &[usize],
    position_m: &[f64],
    cost: &[f64],
    no_bottom_cost: &[f64],
    jump_db_per_m: f64,
    switch_db: f64,
    lag: Option<usize>,
    out: &mut Vec<i64>,
) -> Result<()> {
    let n = check(
        offsets,
        position_m,
        cost,
        no_bottom_cost,
        jump_db_per_m,
        switch_db,
    )?;
    out.clear();
    if n == 0 {
        return Ok(());
    }
    let cap = 2.0 * switch_db;
    // Ping i's states are base(i) .. base(i) + K_i (no bottom last), with
    // base(i) = offsets[i] + i; `back` holds each state's predecessor (a
    // state of the previous ping), `end` each ping's best end state.
    let base = |i: usize| offsets[i] + i;
    let mut back = vec![0usize; position_m.len() + n];
    let mut end = vec![0usize; n];
    let widest = offsets.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0) + 1;
    let mut prev: Vec<f64> = Vec::with_capacity(widest);
    let mut cur: Vec<f64> = Vec::with_capacity(widest);

    // Ping 0: the emissions.
    prev.extend_from_slice(&cost[..offsets[1]]);
    prev.push(no_bottom_cost[0]);
    end[0] = first_min(&prev);

    for i in 1..n {
        let (pa, pb) = (
            &position_m[offsets[i - 1]..offsets[i]],
            &position_m[offsets[i]..offsets[i + 1]],
        );
        let (ka, prev_base) = (pa.len(), base(i - 1));
        let eb = &cost[offsets[i]..offsets[i + 1]];
        cur.clear();
        for (b, (&xb, &e)) in pb.iter().zip(eb).enumerate() {
            // From the previous ping's candidates, then from its no bottom.
            let (mut best, mut arg) = (f64::INFINITY, usize::MAX);
            for (a, (&xa, &d)) in pa.iter().zip(&prev).enumerate() {
                let jump = jump_db_per_m * (xb - xa).abs();
                let v = d + if jump < cap { jump } else { cap };
                if arg == usize::MAX || v < best {
                    (best, arg) = (v, a);
                }
            }
            let v = prev[ka] + switch_db;
            if arg == usize::MAX || v < best {
                (best, arg) = (v, ka);
            }
            back[base(i) + b] = prev_base + arg;
            cur.push(best + e);
        }
        // No bottom: from a candidate (switch_db) or from no bottom (0).
        let (mut best, mut arg) = (f64::INFINITY, usize::MAX);
        for (a, &d) in prev.iter().enumerate() {
            let v = d + if a < ka { switch_db } else { 0.0 };
            if arg == usize::MAX || v < best {
                (best, arg) = (v, a);
            }
        }
        back[base(i) + pb.len()] = prev_base + arg;
        cur.push(best + no_bottom_cost[i]);
        end[i] = base(i) + first_min(&cur);
        std::mem::swap(&mut prev, &mut cur);
    }

    // The decisions: ping i's state on the path back from end[min(i + L, n - 1)].
    let local = |i: usize, state: usize| -> i64 {
        let k = state - base(i);
        if k == offsets[i + 1] - offsets[i] {
            -1
        } else {
            k as i64
        }
    };
    out.resize(n, -1);
    let lag = lag.map_or(n - 1, |l| l.min(n - 1));
    // The last lag + 1 pings all decide from the last ping: one walk back.
    let mut state = end[n - 1];
    for i in (n - 1 - lag..n).rev() {
        out[i] = local(i, state);
        if i > 0 {
            state = back[state];
        }
    }
    for i in 0..n - 1 - lag {
        let mut state = end[i + lag];
        for _ in 0..lag {
            state = back[state];
        }
        out[i] = local(i, state);
    }
    Ok(())
}

/// The first index of the least value (NaN never replaces; an empty slice: 0).
fn first_min(d: &[f64]) -> usize {
    let mut arg = 0;
    for (k, &v) in d.iter().enumerate().skip(1) {
        if v < d[arg] {
            arg = k;
        }
    }
    arg
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch: each ping's candidates as (position, cost), and the
    /// no-bottom costs.
    struct Batch {
        offsets: Vec<usize>,
        position: Vec<f64>,
        cost: Vec<f64>,
        no_bottom: Vec<f64>,
    }

    fn batch(pings: &[&[(f64, f64)]], no_bottom: &[f64]) -> Batch {
        let mut b = Batch {
            offsets: vec![0],
            position: Vec::new(),
            cost: Vec::new(),
            no_bottom: no_bottom.to_vec(),
        };
        for p in pings {
            for &(x, c) in *p {
                b.position.push(x);
                b.cost.push(c);
            }
            b.offsets.push(b.position.len());
        }
        b
    }

    fn run(b: &Batch, jump: f64, switch: f64, lag: Option<usize>) -> Vec<i64> {
        let mut out = vec![7; 3]; // cleared by track
        track(
            &b.offsets,
            &b.position,
            &b.cost,
            &b.no_bottom,
            jump,
            switch,
            lag,
            &mut out,
        )
        .unwrap();
        out
    }

    /// The first `m` pings of `b`.
    fn prefix(b: &Batch, m: usize) -> Batch {
        let k = b.offsets[m];
        Batch {
            offsets: b.offsets[..=m].to_vec(),
            position: b.position[..k].to_vec(),
            cost: b.cost[..k].to_vec(),
            no_bottom: b.no_bottom[..m].to_vec(),
        }
    }

    /// A deterministic jumble of `n` pings of 0 to 4 candidates (an LCG).
    fn jumble(n: usize, seed: u64) -> Batch {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as f64 / (1u64 << 31) as f64
        };
        let mut pings = Vec::new();
        let mut no_bottom = Vec::new();
        for _ in 0..n {
            let k = (next() * 5.0) as usize;
            let p: Vec<(f64, f64)> = (0..k)
                .map(|_| ((next() * 20.0).round(), (next() * 12.0 - 8.0).round()))
                .collect();
            pings.push(p);
            no_bottom.push((next() * 4.0 - 2.0).round());
        }
        let refs: Vec<&[(f64, f64)]> = pings.iter().map(|p| p.as_slice()).collect();
        batch(&refs, &no_bottom)
    }

    const BED: (f64, f64) = (10.0, -5.0);

    #[test]
    fn a_cloud_in_one_ping_above_a_persistent_bed_is_not_chosen() {
        // Ping 2's cloud (listed first) beats the bed there by 3, but leaving
        // the bed and coming back costs 2 x 7 (jump 1 dB/m, 7 m).
        let cloud: &[(f64, f64)] = &[(3.0, -8.0), BED];
        let b = batch(&[&[BED], &[BED], cloud, &[BED], &[BED]], &[0.0; 5]);
        assert_eq!(run(&b, 1.0, 4.0, None), [0, 0, 1, 0, 0]);
        // Alone, ping 2 would take the cloud.
        assert_eq!(run(&batch(&[cloud], &[0.0]), 1.0, 4.0, None), [0]);
    }

    #[test]
    fn a_bed_that_steps_and_stays_is_followed_after_the_step() {
        // A 5 m step at 10 dB/m: 50 dB, capped at 2 x switch_db = 8, paid once.
        let deep: &[(f64, f64)] = &[(15.0, -5.0)];
        let b = batch(&[&[BED], &[BED], &[BED], deep, deep, deep, deep], &[0.0; 7]);
        assert_eq!(run(&b, 10.0, 4.0, None), [0; 7]);
        // Also with the old depth still faintly there: it loses 4 per ping.
        let both: &[(f64, f64)] = &[(10.0, -1.0), (15.0, -5.0)];
        let b = batch(&[&[BED], &[BED], &[BED], both, both, both, both], &[0.0; 7]);
        assert_eq!(run(&b, 10.0, 4.0, None), [0, 0, 0, 1, 1, 1, 1]);
    }

    #[test]
    fn a_one_ping_step_is_not_followed() {
        // Ping 2 alone sees the bed 5 m off: two capped jumps (16) cost more
        // than two switches (8) minus its 5 dB.
        let b = batch(
            &[&[BED], &[BED], &[(15.0, -5.0)], &[BED], &[BED]],
            &[0.0; 5],
        );
        assert_eq!(run(&b, 10.0, 4.0, None), [0, 0, -1, 0, 0]);
        // With a weaker echo at the old depth there, that one is kept.
        let b = batch(
            &[
                &[BED],
                &[BED],
                &[(15.0, -5.0), (10.0, -2.0)],
                &[BED],
                &[BED],
            ],
            &[0.0; 5],
        );
        assert_eq!(run(&b, 10.0, 4.0, None), [0, 0, 1, 0, 0]);
    }

    #[test]
    fn an_all_positive_cost_batch_is_all_no_bottom() {
        let p: &[(f64, f64)] = &[(10.0, 0.5), (12.0, 3.0)];
        let b = batch(&[p, p, p, p], &[0.0; 4]);
        for lag in [None, Some(0), Some(2)] {
            assert_eq!(run(&b, 1.0, 4.0, lag), [-1; 4]);
        }
    }

    /// Five pings, no candidate but one in ping 2, `advantage` better than
    /// its no-bottom state; switch_db = 4.
    fn isolated_echo(advantage: f64) -> Vec<i64> {
        let b = batch(&[&[], &[], &[(10.0, -advantage)], &[], &[]], &[0.0; 5]);
        run(&b, 1.0, 4.0, None)
    }

    #[test]
    fn an_isolated_echo_is_dropped_unless_it_pays_for_two_switches() {
        let below = f64::from_bits(8f64.to_bits() - 1);
        let above = f64::from_bits(8f64.to_bits() + 1);
        assert_eq!(isolated_echo(below), [-1; 5]);
        // Exactly 2 x switch_db: a tie, and ties go to the first state, the
        // candidate, in ping 3's choice of predecessor.
        assert_eq!(isolated_echo(8.0), [-1, -1, 0, -1, -1]);
        assert_eq!(isolated_echo(above), [-1, -1, 0, -1, -1]);
        assert_eq!(isolated_echo(20.0), [-1, -1, 0, -1, -1]);
    }

    #[test]
    fn ties_go_to_the_first_state() {
        // One ping: equal candidates, and a candidate equal to no bottom.
        let b = batch(&[&[(3.0, -1.0), (9.0, -1.0)]], &[0.0]);
        assert_eq!(run(&b, 1.0, 4.0, None), [0]);
        let b = batch(&[&[(3.0, 0.0)]], &[0.0]);
        assert_eq!(run(&b, 1.0, 4.0, None), [0]);
        // Predecessors: ping 1's candidate is reached from ping 0's first
        // (10 m, -1 + 0) as cheaply as from its second (9 m, -2 + 1): the
        // first. A causal filter takes ping 0's best alone, the second.
        let b = batch(&[&[(10.0, -1.0), (9.0, -2.0)], &[(10.0, -1.0)]], &[0.0; 2]);
        assert_eq!(run(&b, 1.0, 4.0, None), [0, 0]);
        assert_eq!(run(&b, 1.0, 4.0, Some(0)), [1, 0]);
    }

    #[test]
    fn a_fixed_lag_is_the_whole_sequence_of_a_prefix() {
        // Ping i at lag L is ping i of the whole-sequence path over pings
        // 0..=min(i + L, n - 1); L = 0 is the causal filter (the prefix's end).
        for seed in 0..20 {
            let b = jumble(25, seed);
            let n = b.no_bottom.len();
            for lag in [0, 1, 2, 5] {
                let got = run(&b, 0.7, 3.0, Some(lag));
                for (i, &g) in got.iter().enumerate() {
                    let want = run(&prefix(&b, (i + lag).min(n - 1) + 1), 0.7, 3.0, None)[i];
                    assert_eq!(g, want, "seed {seed} lag {lag} ping {i}");
                }
            }
        }
    }

    #[test]
    fn a_lag_past_the_end_is_the_whole_sequence() {
        for seed in 0..20 {
            let b = jumble(15, seed);
            let whole = run(&b, 0.7, 3.0, None);
            for lag in [14, 15, 1000, usize::MAX] {
                assert_eq!(run(&b, 0.7, 3.0, Some(lag)), whole, "seed {seed}");
            }
        }
    }

    #[test]
    fn empty_pings_and_empty_batches() {
        // A ping without candidates is no bottom, and the bed is taken up
        // again after it.
        let b = batch(&[&[BED], &[], &[BED], &[]], &[0.0; 4]);
        assert_eq!(run(&b, 1.0, 1.0, None), [0, -1, 0, -1]);
        let b = batch(&[&[], &[], &[]], &[1.0, -1.0, 0.0]);
        assert_eq!(run(&b, 1.0, 1.0, Some(0)), [-1; 3]);
        for lag in [None, Some(0), Some(3)] {
            assert!(run(&batch(&[], &[]), 1.0, 1.0, lag).is_empty());
        }
    }

    #[test]
    fn every_bad_input_names_its_argument() {
        let b = batch(&[&[BED, (12.0, -1.0)], &[BED]], &[0.0; 2]);
        let call = |offsets: &[usize], pos: &[f64], cost: &[f64], nb: &[f64], j: f64, s: f64| {
            let mut out = Vec::new();
            track(offsets, pos, cost, nb, j, s, None, &mut out)
                .unwrap_err()
                .argument()
        };
        let (o, p, c, nb) = (
            &b.offsets[..],
            &b.position[..],
            &b.cost[..],
            &b.no_bottom[..],
        );
        assert_eq!(call(&[], &[], &[], &[], 1.0, 1.0), Some("offsets"));
        assert_eq!(call(&[1, 2, 3], p, c, nb, 1.0, 1.0), Some("offsets"));
        assert_eq!(
            call(&[0, 2, 1, 3], p, c, &[0.0; 3], 1.0, 1.0),
            Some("offsets")
        );
        assert_eq!(call(&[0, 2, 2], p, c, nb, 1.0, 1.0), Some("offsets"));
        assert_eq!(call(&[0, 2, 4], p, c, nb, 1.0, 1.0), Some("offsets"));
        assert_eq!(call(o, p, &c[..2], nb, 1.0, 1.0), Some("cost"));
        assert_eq!(call(o, p, c, &nb[..1], 1.0, 1.0), Some("no_bottom_cost"));
        assert_eq!(call(o, p, c, &[0.0; 3], 1.0, 1.0), Some("no_bottom_cost"));
        assert_eq!(
            call(o, &[10.0, f64::NAN, 10.0], c, nb, 1.0, 1.0),
            Some("position_m")
        );
        assert_eq!(
            call(o, p, &[0.0, f64::INFINITY, 0.0], nb, 1.0, 1.0),
            Some("cost")
        );
        assert_eq!(
            call(o, p, c, &[f64::NEG_INFINITY, 0.0], 1.0, 1.0),
            Some("no_bottom_cost")
        );
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(call(o, p, c, nb, bad, 1.0), Some("jump_db_per_m"));
            assert_eq!(call(o, p, c, nb, 1.0, bad), Some("switch_db"));
        }
        // Zero is allowed for both.
        let mut out = Vec::new();
        track(o, p, c, nb, 0.0, 0.0, Some(0), &mut out).unwrap();
        assert_eq!(out.len(), 2);
    }
}
