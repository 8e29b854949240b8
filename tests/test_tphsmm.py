import numpy as np
import pytest

from compliant import GMM, TPHSMM
from compliant.data import two_frame_transport
from compliant.models.tphsmm import duration_log_pmf, hsmm_forward

STATE_MEANS = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
DURATIONS = np.array([20.0, 40.0, 30.0])  # mean duration of each state [samples]
DURATION_SD = np.array([2.0, 4.0, 3.0])  # [samples]
DT = 0.01


def synthetic_sequences(rng, n_demos=30, durations=None, noise=0.2):
    """Left-to-right sequences through three well-separated 2-D states.

    Returns X (N, 2), the lengths, the true state of every sample and the true durations.
    """
    X, lengths, states, drawn = [], [], [], []
    for _ in range(n_demos):
        if durations is None:
            n = np.maximum(np.round(rng.normal(DURATIONS, DURATION_SD)), 3).astype(int)
        else:
            n = np.asarray(durations, dtype=int)
        s = np.repeat(np.arange(3), n)
        X.append(STATE_MEANS[s] + noise * rng.standard_normal((len(s), 2)))
        lengths.append(len(s))
        states.append(s)
        drawn.append(n)
    return np.concatenate(X), np.array(lengths), np.concatenate(states), np.array(drawn)


def identity_frames(d=2, p=1):
    return np.broadcast_to(np.eye(d), (p, d, d)).copy(), np.zeros((p, d))


@pytest.fixture
def fitted(rng):
    X, lengths, _, _ = synthetic_sequences(rng)
    A, b = identity_frames()
    return TPHSMM(n_components=3, dt=DT, random_state=0).fit(X, A, b, lengths)


def left_to_right(durations_s, stds_s, dt=DT, d=2, end_last=1.0):
    k = len(durations_s)
    transition = np.zeros((k, k))
    transition[np.arange(k - 1), np.arange(1, k)] = 1.0
    transition[-1, 0] = 1.0  # taken with probability 1 − end_last: the task starts over
    end = np.zeros(k)
    end[-1] = end_last
    means = np.arange(k)[:, None] * np.ones((1, d)) * 5.0
    return TPHSMM.from_params(
        priors=np.eye(k)[0],
        means=means[None],
        covariances=np.broadcast_to(0.1 * np.eye(d), (1, k, d, d)),
        transition=transition,
        duration_means=np.asarray(durations_s, dtype=float),
        duration_stds=np.asarray(stds_s, dtype=float),
        dt=dt,
        end=end,
    )


def test_activations_sum_to_one_open_loop_filtered_and_online(fitted, rng):
    A, b = identity_frames()
    X = rng.normal(scale=5.0, size=(300, 2))
    h_open = fitted.activation(300)
    h_filt = fitted.filter(X, A, b)
    f = fitted.online(A, b)
    h_online = np.array([f.step(x) for x in X])
    for h in (h_open, h_filt, h_online):
        assert np.all(h >= 0)
        np.testing.assert_allclose(h.sum(axis=1), 1.0, atol=1e-12)


def test_observation_far_from_every_state_keeps_activation_finite(fitted):
    A, b = identity_frames()
    X = np.array([[0.0, 0.0], [1e6, -1e6], [1e8, 3.0], [0.0, 0.0]])
    h = fitted.filter(X, A, b)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(axis=1), 1.0, atol=1e-12)


def test_left_to_right_with_near_zero_duration_spread_stays_each_state_its_mean_duration():
    durations = np.array([0.10, 0.30, 0.20, 0.50])  # [s] = 10, 30, 20, 50 samples at DT
    model = left_to_right(durations, stds_s=np.full(4, 1e-4))
    h = model.activation(100)
    assert np.all(h.max(axis=1) > 1 - 1e-12)  # one state at a time
    states = h.argmax(axis=1)
    change = np.flatnonzero(np.diff(states)) + 1
    runs = np.diff(np.concatenate([[0], change]))
    np.testing.assert_array_equal(states[np.concatenate([[0], change])], [0, 1, 2, 3])
    np.testing.assert_array_equal(runs, np.round(durations[:3] / DT).astype(int))
    assert np.all(states[60:] == 3)  # the last state holds once the task has ended


def test_a_task_that_ended_stays_ended():
    # Each visit of the last state ends the task with probability 0.9; the other 0.1 starts
    # over. Ended mass is absorbed: were it left to exit again at every step, 10 % of it
    # would leave per step.
    model = left_to_right(np.array([0.10, 0.30, 0.20, 0.50]), np.full(4, 1e-4), end_last=0.9)
    h = model.activation(400)
    np.testing.assert_allclose(h[109, 3], 1.0)  # 10 + 30 + 20 + 50 samples
    np.testing.assert_allclose(h[110, 3], 0.9)  # the restarted 10 % is in state 0
    assert np.all(h[110:, 3] >= 0.9 - 1e-12)  # absorbed: the first 90 % never leaves
    assert h[-1, 3] > 0.99


def test_duration_spread_blurs_the_open_loop_phase():
    # The same chain with a 50 ms spread is no longer one-hot: the sharp test above could fail.
    model = left_to_right(np.array([0.10, 0.30, 0.20, 0.50]), stds_s=np.full(4, 0.05))
    assert model.activation(100).max(axis=1).min() < 0.9


def hmm_forward(log_b, priors, transition):
    """Rabiner (1989) Eq. 19–20, normalised every step."""
    alpha = priors * np.exp(log_b[0] - log_b[0].max())
    out = [alpha / alpha.sum()]
    for row in log_b[1:]:
        alpha = (out[-1] @ transition) * np.exp(row - row.max())
        out.append(alpha / alpha.sum())
    return np.array(out)


def test_geometric_durations_reduce_the_hsmm_to_the_hmm_forward_pass(rng):
    k, t_len, d_max = 4, 200, 1500
    stay = rng.uniform(0.6, 0.95, size=k)
    jumps = rng.dirichlet(np.ones(k - 1), size=k)
    hmm_a = np.zeros((k, k))
    for i in range(k):
        hmm_a[i, np.arange(k) != i] = (1 - stay[i]) * jumps[i]
        hmm_a[i, i] = stay[i]
    priors = rng.dirichlet(np.ones(k))
    log_b = rng.normal(scale=2.0, size=(t_len, k))

    d = np.arange(1, d_max + 1)
    pmf = (1 - stay[:, None]) * stay[:, None] ** (d - 1)
    pmf /= pmf.sum(axis=1, keepdims=True)  # truncation at d_max: below 1e-30 here
    hsmm_a = hmm_a * (1 - np.eye(k)) / (1 - stay[:, None])
    h = hsmm_forward(log_b, priors, hsmm_a, np.zeros(k), pmf)
    np.testing.assert_allclose(h, hmm_forward(log_b, priors, hmm_a), atol=1e-10)


def test_gaussian_durations_differ_from_the_hmm_forward_pass(rng):
    # The comparison above can fail: a peaked duration is not geometric.
    k = 3
    stay = np.full(k, 0.9)
    hmm_a = np.full((k, k), 0.05) + np.diag(stay - 0.05)
    log_b = rng.normal(scale=0.5, size=(100, k))
    pmf = np.exp(duration_log_pmf(np.full(k, 0.1), np.full(k, 0.01), DT, 60))
    hsmm_a = hmm_a * (1 - np.eye(k)) / (1 - stay[:, None])
    h = hsmm_forward(log_b, np.ones(k) / k, hsmm_a, np.zeros(k), pmf)
    assert np.abs(h - hmm_forward(log_b, np.ones(k) / k, hmm_a)).max() > 0.05


def test_duration_pmf_is_a_truncated_gaussian_on_the_sample_grid():
    log_p = duration_log_pmf(np.array([0.2, 5.0]), np.array([0.03, 1.0]), DT, 50)
    p = np.exp(log_p)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-12)
    assert np.argmax(p[0]) + 1 == 20  # d = 20 samples = 0.2 s
    assert np.argmax(p[1]) + 1 == 50  # the mean beyond D_max piles up at D_max


def test_fit_recovers_known_durations_transitions_and_start(rng):
    X, lengths, _, drawn = synthetic_sequences(rng, n_demos=40)
    A, b = identity_frames()
    model = TPHSMM(n_components=3, dt=DT, random_state=0).fit(X, A, b, lengths)
    true_mean = drawn.mean(axis=0) * DT
    true_sd = drawn.std(axis=0) * DT
    # Well-separated states: the segmentation is exact up to a sample at each boundary.
    np.testing.assert_allclose(model.duration_means_, true_mean, atol=1.01 * DT)
    np.testing.assert_allclose(model.duration_stds_, true_sd, rtol=0.25)
    np.testing.assert_allclose(np.diag(model.transition_), 0.0)
    np.testing.assert_allclose(model.transition_.sum(axis=1), 1.0)
    assert model.transition_[0, 1] > 0.99 and model.transition_[1, 2] > 0.99
    assert model.end_[2] > 0.99 and model.end_[0] == 0 and model.end_[1] == 0
    assert model.priors_[0] > 0.99
    assert model.max_duration_ == int(np.ceil(3 * model.duration_means_.max() / DT))


def test_fit_floors_the_spread_of_identical_durations_at_dt(rng):
    X, lengths, _, _ = synthetic_sequences(rng, n_demos=5, durations=[10, 20, 15])
    A, b = identity_frames()
    model = TPHSMM(n_components=3, dt=DT, random_state=0).fit(X, A, b, lengths)
    np.testing.assert_allclose(model.duration_means_, [0.10, 0.20, 0.15], atol=1e-12)
    np.testing.assert_allclose(model.duration_stds_, DT)


def test_observed_partner_progress_moves_the_phase(fitted, rng):
    # The partner lingers: state 1 lasts 100 samples instead of the demonstrated 40.
    X, _, truth, _ = synthetic_sequences(rng, n_demos=1, durations=[20, 100, 30])
    A, b = identity_frames()
    filtered = fitted.filter(X, A, b).argmax(axis=1)
    clock = fitted.filter(X, A, b, emission_weight=0.0).argmax(axis=1)
    assert np.mean(filtered == truth) > 0.97
    assert np.mean(clock == truth) < 0.75  # durations alone run ahead of the partner


def test_zero_emission_weight_filter_is_the_open_loop_activation(fitted, rng):
    A, b = identity_frames()
    X = rng.normal(size=(150, 2))
    np.testing.assert_allclose(fitted.filter(X, A, b, emission_weight=0.0), fitted.activation(150))


def test_online_filter_matches_the_batch_filter_with_moving_frames(fitted, rng):
    X, _, _, _ = synthetic_sequences(rng, n_demos=1)
    t_len = len(X)
    shift = np.cumsum(rng.normal(scale=0.05, size=(t_len, 2)), axis=0)
    A = np.broadcast_to(np.eye(2), (t_len, 1, 2, 2))
    b = shift[:, None, :]
    batch = fitted.filter(X + shift, A, b)
    f = fitted.online(A[0], b[0])
    online = []
    for t in range(t_len):
        f.update_frames(A[t], b[t])
        online.append(f.step(X[t] + shift[t]))
    np.testing.assert_allclose(np.array(online), batch, atol=1e-12)
    f.reset()
    np.testing.assert_allclose(f.step(X[0] + shift[0]), batch[0], atol=1e-12)


def test_filter_follows_the_frames_not_the_global_position(fitted, rng):
    X, _, truth, _ = synthetic_sequences(rng, n_demos=1)
    A, b = identity_frames()
    moved = fitted.filter(X + [10.0, -3.0], A, b + [10.0, -3.0])
    np.testing.assert_allclose(moved, fitted.filter(X, A, b), atol=1e-9)
    # Not moving the frames with the data leaves the phase estimate unrelated to the truth.
    stale = fitted.filter(X + [10.0, -3.0], A, b).argmax(axis=1)
    assert np.mean(stale == truth) < 0.8


def test_reference_is_the_moment_matched_mixture_of_active_states(fitted):
    A, b = identity_frames()
    gmm = fitted.product(A, b)
    h = np.array([0.2, 0.5, 0.3])
    mean, cov = fitted.reference(h, A, b)
    want_mean = h @ gmm.means_
    dev = gmm.means_ - want_mean
    want_cov = np.einsum("k,kij->ij", h, gmm.covariances_) + np.einsum("k,ki,kj->ij", h, dev, dev)
    np.testing.assert_allclose(mean, want_mean, atol=1e-12)
    np.testing.assert_allclose(cov, want_cov, atol=1e-12)
    one_mean, one_cov = fitted.reference(np.eye(3)[1:2], A, b)
    np.testing.assert_allclose(one_mean[0], gmm.means_[1], atol=1e-12)
    np.testing.assert_allclose(one_cov[0], gmm.covariances_[1], atol=1e-12)


def test_fit_on_transport_demonstrations_orders_states_along_the_task():
    demos = two_frame_transport(n_demos=6, n_steps=200, random_state=0)
    fields = ("x", "dx", "f")
    X, lengths = demos.stack(fields)
    A, b = demos.stack_frames(fields)
    dt = float(demos[0].t[1] - demos[0].t[0])
    model = TPHSMM(n_components=8, dt=dt, random_state=0).fit(X, A, b, lengths)
    assert model.means_.shape == (2, 8, 9) and model.covariances_.shape == (2, 8, 9, 9)
    np.testing.assert_array_equal(model.transition_[:-1].argmax(axis=1), np.arange(1, 8))
    np.testing.assert_allclose(model.duration_means_.sum(), 200 * dt, rtol=0.05)
    # A held-out demonstration's phase, filtered online, follows its own segmentation.
    h = model.filter(X[:200], A[:200], b[:200])
    assert np.mean(h.argmax(axis=1) == model.state_sequences_[0]) > 0.95


def test_save_load_round_trip_preserves_the_filter(fitted, tmp_path, rng):
    path = tmp_path / "hsmm.npz"
    fitted.save(path, info={"fields": ["x"]})
    loaded = TPHSMM.load(path)
    assert loaded.info == {"fields": ["x"]} and loaded.max_duration_ == fitted.max_duration_
    A, b = identity_frames()
    X = rng.normal(scale=3.0, size=(80, 2))
    np.testing.assert_allclose(loaded.filter(X, A, b), fitted.filter(X, A, b), atol=1e-14)


def test_load_refuses_damaged_files(fitted, tmp_path):
    path = tmp_path / "hsmm.npz"
    fitted.save(path)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match="path"):
        TPHSMM.load(truncated)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["transition"] = arrays["transition"] + 0.5 * np.eye(3)
    tampered = tmp_path / "tampered.npz"
    np.savez(tampered, **arrays)
    with pytest.raises(ValueError, match="transition"):
        TPHSMM.load(tampered)
    other = tmp_path / "gmm.npz"
    GMM.from_params([0.5, 0.5], np.zeros((2, 1)), np.ones((2, 1, 1))).save(other)
    with pytest.raises(ValueError, match="TPHSMM"):
        TPHSMM.load(other)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_components": 1}, "n_components"),
        ({"dt": 0.0}, "dt"),
        ({"emission_weight": 1.5}, "emission_weight"),
        ({"max_duration": 0}, "max_duration"),
        ({"max_duration": 10**6}, "max_duration: 1000000 samples"),
        ({"transition_prior": -1.0}, "transition_prior"),
    ],
)
def test_fit_refuses_bad_hyper_parameters(rng, kwargs, match):
    X, lengths, _, _ = synthetic_sequences(rng, n_demos=3)
    A, b = identity_frames()
    with pytest.raises(ValueError, match=match):
        TPHSMM(**{"n_components": 3, "dt": DT, **kwargs}).fit(X, A, b, lengths)


def test_from_params_refuses_durations_longer_than_the_filter_holds():
    with pytest.raises(ValueError, match=r"max_duration: .* downsample"):
        left_to_right(np.array([1.0, 100.0]), np.array([0.1, 1.0]), dt=1e-3)
    with pytest.raises(ValueError, match="priors: expected at least 2 states"):
        left_to_right(np.array([1.0]), np.array([0.1]))


def test_fit_refuses_bad_lengths_and_short_demonstrations(rng):
    X, lengths, _, _ = synthetic_sequences(rng, n_demos=3)
    A, b = identity_frames()
    with pytest.raises(ValueError, match="lengths: sums"):
        TPHSMM(n_components=3, dt=DT).fit(X, A, b, lengths[:-1])
    with pytest.raises(ValueError, match="lengths: every demonstration"):
        TPHSMM(n_components=3, dt=DT).fit(X[:62], A, b, [60, 2])


def test_queries_refuse_bad_shapes(fitted):
    A, b = identity_frames()
    f = fitted.online(A, b)
    with pytest.raises(ValueError, match="x_obs"):
        f.step(np.zeros(3))
    with pytest.raises(ValueError, match="X_obs"):
        fitted.filter(np.zeros((5, 3)), A, b)
    with pytest.raises(ValueError, match="A: expected one frame set per observation"):
        fitted.filter(np.zeros((5, 2)), np.broadcast_to(A, (4, 1, 2, 2)), np.zeros((4, 1, 2)))
    with pytest.raises(ValueError, match="h:"):
        fitted.reference(np.ones(3), A, b)
    with pytest.raises(ValueError, match="not fitted"):
        TPHSMM().activation(3)


def test_partner_holding_a_state_far_beyond_its_duration_keeps_the_phase_there(fitted, rng):
    # State 1 lasts 40 ± 4 samples; the partner holds it for 250 (55 σ, beyond D_max = 120).
    X, _, truth, _ = synthetic_sequences(rng, n_demos=1, durations=[20, 250, 30])
    A, b = identity_frames()
    h = fitted.filter(X, A, b)
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(axis=1), 1.0, atol=1e-12)
    # Past D_max the state must be left, and the observation brings the filter straight back.
    assert np.mean(h.argmax(axis=1) == truth) > 0.97


def test_emission_dims_leave_the_other_features_out_of_the_phase(fitted, rng):
    X, _, truth, _ = synthetic_sequences(rng, n_demos=1)
    A, b = identity_frames()
    corrupted = X.copy()
    corrupted[:, 1] = rng.normal(scale=100.0, size=len(X))  # feature 1 is garbage
    h = fitted.filter(corrupted, A, b, dims=[0])
    np.testing.assert_allclose(h, fitted.filter(X, A, b, dims=[0]), atol=1e-12)
    f = fitted.online(A, b, dims=[0])
    np.testing.assert_allclose(np.array([f.step(x) for x in corrupted]), h, atol=1e-12)
    # States 1 and 2 differ only in feature 1: with it left out they cannot be told apart...
    assert np.mean(h.argmax(axis=1) == truth) < 0.97
    # ...and with it in, the garbage misleads the filter.
    assert np.mean(fitted.filter(corrupted, A, b).argmax(axis=1) == truth) < 0.9
    with pytest.raises(ValueError, match="dims"):
        fitted.filter(X, A, b, dims=[2])
