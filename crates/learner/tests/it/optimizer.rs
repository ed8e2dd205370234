//! Adam / AdamW against PyTorch, gradient clipping against `clip_grad_norm_`, Polyak averaging.

use candle_core::{DType, Device, Tensor, Var};
use lfgp_learner::{Adam, AdamConfig, hard_update, polyak_update};

/// Five steps on p = [1, −2, 3] with the gradient of Σp², lr 0.1, wd 0.1. PyTorch:
/// ```python
/// p = torch.tensor([1., -2., 3.], dtype=torch.float64, requires_grad=True)
/// opt = torch.optim.AdamW([p], lr=0.1, weight_decay=0.1)   # or torch.optim.Adam(...)
/// for _ in range(5):
///     opt.zero_grad(); (p ** 2).sum().backward(); opt.step()
/// ```
fn five_steps(config: AdamConfig, dtype: DType) -> anyhow::Result<Vec<f64>> {
    let p = Var::from_tensor(&Tensor::new(&[1.0f64, -2.0, 3.0], &Device::Cpu)?.to_dtype(dtype)?)?;
    let mut opt = Adam::new(vec![("p".into(), p.clone())], config)?;
    for _ in 0..5 {
        let grads = p.as_tensor().sqr()?.sum_all()?.backward()?;
        opt.step(&grads)?;
    }
    assert_eq!(opt.steps(), 5);
    Ok(p.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?)
}

fn assert_close(got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() <= tol, "got {got:?}, want {want:?}");
    }
}

#[test]
fn adamw_matches_torch() -> anyhow::Result<()> {
    let want = [0.469953, -1.415566, 2.365279];
    assert_close(&five_steps(AdamConfig::adamw(0.1, 0.1), DType::F64)?, &want, 1e-6);
    assert_close(&five_steps(AdamConfig::adamw(0.1, 0.1), DType::F32)?, &want, 1e-5);
    Ok(())
}

#[test]
fn adam_with_l2_weight_decay_matches_torch() -> anyhow::Result<()> {
    let want = [0.507964, -1.502956, 2.501779];
    assert_close(&five_steps(AdamConfig::adam(0.1, 0.1), DType::F64)?, &want, 1e-6);
    assert_close(&five_steps(AdamConfig::adam(0.1, 0.1), DType::F32)?, &want, 1e-5);
    Ok(())
}

/// Clipping scales the whole group by max/(‖g‖ + 1e-6) when the norm exceeds max, as
/// `torch.nn.utils.clip_grad_norm_` does; coupled decay makes the scale visible in the step.
#[test]
fn clipping_scales_the_group_gradient() -> anyhow::Result<()> {
    let dev = Device::Cpu;
    let a = Var::from_tensor(&Tensor::new(&[3.0f64, 4.0], &dev)?)?;
    let b = Var::from_tensor(&Tensor::new(&[12.0f64], &dev)?)?;
    let config = AdamConfig::adam(0.01, 0.5).clipped(1.0);
    let mut opt = Adam::new(vec![("a".into(), a.clone()), ("b".into(), b.clone())], config)?;
    // loss = Σa² + Σb² → g = 2·(3, 4, 12), ‖g‖ = 26.
    let loss = (a.as_tensor().sqr()?.sum_all()? + b.as_tensor().sqr()?.sum_all()?)?;
    let report = opt.step(&loss.backward()?)?;
    assert!((report.grad_norm - 26.0).abs() < 1e-12);
    let coef = 1.0 / (26.0 + 1e-6);
    assert!((report.clip_coef - coef).abs() < 1e-15);
    // Reference step by hand: g' = coef·g + wd·p; m = 0.1 g'; v = 0.001 g'²; p −= lr·m̂/(√v̂ + ε).
    let expected: Vec<f64> = [3.0f64, 4.0, 12.0]
        .iter()
        .map(|&p| {
            let g = coef * 2.0 * p + 0.5 * p;
            let m_hat = 0.1 * g / 0.1;
            let v_hat = 0.001 * g * g / 0.001;
            p - 0.01 * m_hat / (v_hat.sqrt() + 1e-8)
        })
        .collect();
    let got: Vec<f64> = a.as_tensor().to_vec1::<f64>()?.into_iter().chain(b.as_tensor().to_vec1::<f64>()?).collect();
    assert_close(&got, &expected, 1e-13);

    // Under the limit nothing is scaled.
    let mut opt = Adam::new(vec![("a".into(), a.clone())], AdamConfig::adamw(0.01, 0.0).clipped(1e6))?;
    let report = opt.step(&a.as_tensor().sqr()?.sum_all()?.backward()?)?;
    assert_eq!(report.clip_coef, 1.0);
    Ok(())
}

#[test]
fn variables_without_gradient_are_skipped() -> anyhow::Result<()> {
    let dev = Device::Cpu;
    let used = Var::from_tensor(&Tensor::new(&[1.0f64], &dev)?)?;
    let unused = Var::from_tensor(&Tensor::new(&[5.0f64], &dev)?)?;
    let mut opt = Adam::new(vec![("used".into(), used.clone()), ("unused".into(), unused.clone())], AdamConfig::adamw(0.1, 0.1))?;
    opt.step(&used.as_tensor().sqr()?.sum_all()?.backward()?)?;
    // Weight decay is not applied to a parameter without a gradient (PyTorch skips it).
    assert_eq!(unused.as_tensor().to_vec1::<f64>()?, vec![5.0]);
    assert_ne!(used.as_tensor().to_vec1::<f64>()?, vec![1.0]);
    Ok(())
}

#[test]
fn polyak_and_hard_update() -> anyhow::Result<()> {
    let dev = Device::Cpu;
    let online = Tensor::new(&[[1.0f64, 2.0], [3.0, 4.0]], &dev)?;
    let target = Tensor::new(&[[0.0f64, -2.0], [10.0, 4.0]], &dev)?;
    let view = target.clone(); // shares storage: the update is in place
    polyak_update(&[(online.clone(), target.clone())], 0.25)?;
    let want = [[0.25f64, -1.0], [8.25, 4.0]];
    assert_eq!(view.to_vec2::<f64>()?, want.iter().map(|r| r.to_vec()).collect::<Vec<_>>());
    let online32 = online.to_dtype(DType::F32)?;
    let target32 = Tensor::zeros((2, 2), DType::F32, &dev)?;
    polyak_update(&[(online32.clone(), target32.clone())], 1e-4)?;
    assert_eq!(target32.to_vec2::<f32>()?[1][1], 4.0f32 * 1e-4);
    hard_update(&[(online.clone(), target.clone())])?;
    assert_eq!(view.to_vec2::<f64>()?, online.to_vec2::<f64>()?);
    Ok(())
}
