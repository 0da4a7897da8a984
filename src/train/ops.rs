//! Small tensor helpers of the training core: reading values back,
//! picking mixture components, and one sample of a mixture from given
//! draws.

use burn::tensor::{Device, Tensor, TensorData};

use super::mixture::Mixture;
use super::sac::UpdateError;

/// The first value of `t` as `f64` (NaN when there is none).
pub(super) fn scalar<const D: usize>(t: &Tensor<D>) -> f64 {
    let v = t.clone().detach().into_data().try_to_vec::<f32>().unwrap_or_default();
    f64::from(v.first().copied().unwrap_or(f32::NAN))
}

/// Every value of `t`, flat.
pub(super) fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.detach().into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// The mean of `v` (NaN when empty).
pub(super) fn mean_of(v: &[f32]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().map(|x| f64::from(*x)).sum::<f64>() / v.len() as f64 }
}

/// [`UpdateError::NonFinite`] unless `value` is finite.
pub(super) fn check(what: &'static str, value: f64, update: u64) -> Result<(), UpdateError> {
    if value.is_finite() { Ok(()) } else { Err(UpdateError::NonFinite { what, value, update }) }
}

/// Rows `[B, K, d]` → the component chosen per row by a one-hot `[B, K, 1]`.
pub(super) fn pick(t: Tensor<3>, one_hot: Tensor<3>) -> Tensor<2> {
    let [b, _, d] = t.dims();
    t.mul(one_hot).sum_dim(1).reshape([b, d])
}

/// Component `k` of `[B, K, d]` as `[B, d]`.
pub(super) fn component(t: &Tensor<3>, k: usize) -> Tensor<2> {
    let [b, _, d] = t.dims();
    t.clone().slice([0..b, k..k + 1, 0..d]).reshape([b, d])
}

/// A one-hot `[B, K, 1]` of one component per row.
pub(super) fn one_hot(choice: &[usize], k: usize, dev: &Device) -> Tensor<3> {
    let mut v = vec![0.0f32; choice.len() * k];
    for (r, c) in choice.iter().enumerate() {
        v[r * k + c] = 1.0;
    }
    Tensor::from_data(TensorData::new(v, [choice.len(), k, 1]), dev)
}

/// The largest entry's index per row of `[B, K]` (the first of equals).
pub(super) fn argmax_rows(log_w: Tensor<2>) -> Vec<usize> {
    let [b, k] = log_w.dims();
    let w = to_vec(log_w);
    (0..b)
        .map(|r| {
            let row = &w[r * k..(r + 1) * k];
            row.iter().enumerate().fold(0, |best, (c, v)| if *v > row[best] { c } else { best })
        })
        .collect()
}

/// A component per row from the weights `w` (`[B, K]` flat) and one uniform
/// draw per row.
pub(super) fn choose_components(w: &[f32], k: usize, uniforms: &[f32]) -> Vec<usize> {
    uniforms
        .iter()
        .enumerate()
        .map(|(r, x)| {
            let mut acc = 0.0;
            for c in 0..k {
                acc += w[r * k + c];
                if *x < acc {
                    return c;
                }
            }
            k - 1
        })
        .collect()
}

/// One sample of the mixture `m` per row, `[N, d]` (pre-squash), from the
/// draws of [`super::agent::Agent::sample_draws`].
pub(super) fn sample_with(m: &Mixture, uniforms: &[f32], normals: Vec<f32>) -> Tensor<2> {
    let [b, k, d] = m.mean.dims();
    let dev = m.mean.device();
    let choice = choose_components(&to_vec(m.log_w.clone().exp()), k, uniforms);
    let oh = one_hot(&choice, k, &dev);
    let mean = pick(m.mean.clone(), oh.clone());
    let std = pick(m.log_std.clone().exp(), oh);
    mean.add(std.mul(Tensor::from_data(TensorData::new(normals, [b, d]), &dev)))
}

/// The standard deviation of each component of log-stds `[B, K, d]`, as a
/// mean over the rows and action dimensions (`σ_k`, pre-squash).
pub(super) fn component_stds(log_std: &Tensor<3>) -> Vec<f64> {
    let [_, k, _] = log_std.dims();
    to_vec(log_std.clone().detach().exp().mean_dim(0).mean_dim(2).reshape([k])).into_iter().map(f64::from).collect()
}
