"""The fusion's Kalman estimators, written out on preallocated arrays, against filterpy's
`KalmanFilter` (the reference they replace): the same estimates and covariances to 1e-12
over a recorded sequence of model and FBG values, dropouts and restarts included."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from twin.estimator.fusion import DisturbanceObserver, Noise

POSITION = Noise(model_increment=2e-3, model_disturbance=5e-4, model=1e-3, fbg=1.5e-3)
ANGLES = Noise(model_increment=0.03, model_disturbance=0.01, model=0.02, fbg=0.03)


class FilterpyObserver:
    """`DisturbanceObserver` as it was, on filterpy's predict/update."""

    def __init__(self, n: int, noise: Noise, dt: float) -> None:
        self.n, self.noise = n, noise
        eye, zero = np.eye(n), np.zeros((n, n))
        self.C = np.block([[eye, eye], [eye, zero]])
        self.R = np.diag([noise.model**2] * n + [noise.fbg**2] * n)
        self.filter = KalmanFilter(dim_x=2 * n, dim_z=2 * n, dim_u=n)
        self.filter.F = np.eye(2 * n)
        self.filter.B = np.vstack([eye, zero])
        rates = [noise.model_increment**2] * n + [noise.model_disturbance**2] * n
        self.filter.Q = np.diag(rates) * dt
        self.last: np.ndarray | None = None

    def update(self, model: np.ndarray, fbg: np.ndarray | None) -> np.ndarray:
        f, n = self.filter, self.n
        if self.last is None:
            start = fbg if fbg is not None else model
            f.x = np.concatenate([start, model - start])
            f.P = np.diag([self.noise.fbg**2] * n + [self.noise.fbg**2] * n)
        else:
            f.predict(u=model - self.last)
        self.last = model
        if fbg is None:
            f.update(model, R=self.R[:n, :n], H=self.C[:n])
        else:
            f.update(np.concatenate([model, fbg]), R=self.R, H=self.C)
        f.P = (f.P + f.P.T) / 2
        return f.x[:n].copy()


def recorded_sequence(n: int, scale: float, ticks: int = 600, seed: int = 3):
    """Model values drifting with a bias against a noisy, sometimes dropped FBG."""
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.normal(0.0, scale / 20, (ticks, n)), axis=0)
    bias = np.linspace(0.0, scale, ticks)[:, None] * rng.normal(1.0, 0.2, n)
    model = truth + bias + rng.normal(0.0, scale / 50, (ticks, n))
    fbg = truth + rng.normal(0.0, scale / 10, (ticks, n))
    dropped = (np.arange(ticks) % 97 < 9) | (rng.random(ticks) < 0.05)
    dropped[0] = True  # a start on the model's word alone
    return [(model[k], None if dropped[k] else fbg[k]) for k in range(ticks)]


@pytest.mark.parametrize(("n", "noise", "scale"), [(3, POSITION, 5e-3), (2, ANGLES, 0.2)])
@pytest.mark.parametrize("dt", [0.01, 31 * 0.005])
def test_the_written_out_filter_matches_filterpy(n: int, noise: Noise, scale: float, dt: float):
    sequence = recorded_sequence(n, scale)
    ours, reference = DisturbanceObserver(n, noise, dt), FilterpyObserver(n, noise, dt)
    for k, (model, fbg) in enumerate(sequence):
        if k == 400:  # the loop's restart after a divergence
            ours.reset()
            reference.last = None
        mine, theirs = ours.update(model, fbg), reference.update(model, fbg)
        assert np.abs(mine - theirs).max() <= 1e-12 * scale, k
        assert np.abs(ours.filter.x - reference.filter.x).max() <= 1e-12 * scale, k
        P_scale = np.abs(reference.filter.P).max()
        assert np.abs(ours.filter.P - reference.filter.P).max() <= 1e-12 * P_scale, k


def test_a_non_finite_covariance_gives_a_non_finite_estimate_until_reset() -> None:
    observer = DisturbanceObserver(3, POSITION, 0.01)
    x = np.array([1e-3, 2e-3, 3e-3])
    observer.update(x, x)
    observer.filter.P[:] = np.inf
    assert np.isnan(observer.update(x, x)).all()
    observer.reset()
    assert np.allclose(observer.update(x, x), x)
