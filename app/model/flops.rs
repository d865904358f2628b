//! Analytic FLOP counts of the model, by model-spec.md's convention: matrix multiplies only,
//! 2·m·n·k each; a training step counts as three forward passes.

use super::ModelConfig;

fn mm(m: usize, n: usize, k: usize) -> f64 {
    2.0 * m as f64 * n as f64 * k as f64
}

/// One attention with `tq` queries of width `d_q` over `tk` keys of width `d_kv`.
fn attention(tq: usize, tk: usize, d_q: usize, d_kv: usize, d_inner: usize) -> f64 {
    mm(tq, d_inner, d_q)
        + 2.0 * mm(tk, d_inner, d_kv)
        + 2.0 * mm(tq, tk, d_inner)
        + mm(tq, d_q, d_inner)
}

fn feed_forward(t: usize, d: usize, d_ff: usize) -> f64 {
    2.0 * mm(t, d_ff, d)
}

/// The encoders E and T over `t_v`, `t_a` and `t_t` rows.
pub fn encode(c: &ModelConfig, t_v: usize, t_a: usize, t_t: usize) -> f64 {
    let mut f = 0.0;
    if c.visual_in != c.d_av {
        f += mm(t_v, c.d_av, c.visual_in);
    }
    if c.audio_in != c.d_av {
        f += mm(t_a, c.d_av, c.audio_in);
    }
    if let Some(d_in) = c.text_in
        && d_in != c.d_t
    {
        f += mm(t_t, c.d_t, d_in);
    }
    let d = c.d_av;
    let per_layer = attention(t_a, t_a, d, d, c.d_att)
        + attention(t_v, t_v, d, d, c.d_att)
        + attention(t_a, t_v, d, d, c.d_att)
        + attention(t_v, t_a, d, d, c.d_att)
        + feed_forward(t_a, d, c.d_ff_av)
        + feed_forward(t_v, d, c.d_ff_av)
        + attention(t_t, t_t, c.d_t, c.d_t, c.d_t)
        + feed_forward(t_t, c.d_t, c.d_ff_t);
    f + c.layers as f64 * per_layer
}

/// A decoder (vocabulary `v`) run teacher-forced over `l` positions.
pub fn decode_forced(
    c: &ModelConfig,
    v: usize,
    l: usize,
    t_v: usize,
    t_a: usize,
    t_t: usize,
) -> f64 {
    let per_layer = attention(l, l, c.d_c, c.d_c, c.d_att)
        + attention(l, t_a, c.d_c, c.d_av, c.d_att)
        + attention(l, t_v, c.d_c, c.d_av, c.d_att)
        + attention(l, t_t, c.d_c, c.d_t, c.d_att)
        + mm(l, c.d_c, 3 * c.d_c)
        + feed_forward(l, c.d_c, c.d_ff_c);
    c.layers as f64 * per_layer + mm(l, v, c.d_c)
}

/// Greedy decoding of `steps` tokens with a KV cache: the memories' keys and values once,
/// then one query per step.
pub fn decode_cached(
    c: &ModelConfig,
    v: usize,
    steps: usize,
    t_v: usize,
    t_a: usize,
    t_t: usize,
) -> f64 {
    let memories = [(t_a, c.d_av), (t_v, c.d_av), (t_t, c.d_t)];
    let mut f = 0.0;
    for _ in 0..c.layers {
        for &(t, d) in &memories {
            f += 2.0 * mm(t, c.d_att, d);
        }
    }
    for step in 1..=steps {
        let mut layer = 0.0;
        // Self-attention: this token's q, k, v, then scores over the prefix.
        layer += 3.0 * mm(1, c.d_att, c.d_c) + 2.0 * mm(1, step, c.d_att) + mm(1, c.d_c, c.d_att);
        for &(t, _) in &memories {
            layer += mm(1, c.d_att, c.d_c) + 2.0 * mm(1, t, c.d_att) + mm(1, c.d_c, c.d_att);
        }
        layer += mm(1, c.d_c, 3 * c.d_c) + feed_forward(1, c.d_c, c.d_ff_c);
        f += c.layers as f64 * layer + mm(1, v, c.d_c);
    }
    f
}

/// One segment's inference: encode, then `steps` cached greedy tokens of the action decoder.
pub fn inference(c: &ModelConfig, t_v: usize, t_a: usize, t_t: usize, steps: usize) -> f64 {
    encode(c, t_v, t_a, t_t) + decode_cached(c, c.v_act, steps, t_v, t_a, t_t)
}

/// One multi-task training step at batch `b` with action and caption inputs of `l_act` and
/// `l_cap` tokens: three times the forward pass.
pub fn train_step(
    c: &ModelConfig,
    b: usize,
    t_v: usize,
    t_a: usize,
    t_t: usize,
    l_act: usize,
    l_cap: usize,
) -> f64 {
    let forward = encode(c, t_v, t_a, t_t)
        + decode_forced(c, c.v_act, l_act, t_v, t_a, t_t)
        + decode_forced(c, c.v_cap, l_cap, t_v, t_a, t_t);
    3.0 * b as f64 * forward
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_segment_costs_what_the_specification_says() {
        let c = ModelConfig::preset("paper").unwrap();
        let f = inference(&c, 32, 32, 20, 30);
        assert!((f / 1e9 - 3.34).abs() < 0.005, "{} GFLOP", f / 1e9);
        // The reference's training step: 30 action and 20 caption positions at batch 32.
        let t = train_step(&c, 32, 32, 32, 20, 30, 20);
        assert!((t / 1e9 - 385.57).abs() < 0.01, "{} GFLOP", t / 1e9);
    }
}
