"""MCN: IMR and loss against hand computations, input gathering, trainer API, and learning.

The learning tests use synthetic but physically shaped tuples: each muscle spans 1-3 DoFs with
signed moment arms of 2-5 cm and 500-5000 N of force, varied +-20 % per sample (pose and
force-length dependence), a* ~ U[0, 0.6], small passive torques b; tau_MCN = A a* + b.
"""

from __future__ import annotations

import copy
import math
import time

import pytest
import torch
from tensordict import TensorDict

from exoplore.config import MCNConfig
from exoplore.learn.mcn import (
    IntramuscularRegularizer,
    MCNLoss,
    MuscleCoordinationNetwork,
    make_mcn,
    related_dofs_from_mask,
    relative_torque_error,
)
from exoplore.learn.mcn_trainer import MCNTrainer

torch.set_num_threads(1)

GROUPS = [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]  # e.g. addmag 4 lines, glmed 3, glmin 3


# ---------------------------------------------------------------- IMR


def test_imr_zero_for_equal_activations_in_each_group():
    imr = IntramuscularRegularizer(GROUPS, num_muscles=12)
    a = torch.tensor([0.3] * 4 + [0.7] * 3 + [0.0] * 3 + [0.9, 0.1])  # free muscles 10, 11 differ
    assert imr(a).item() == 0.0


def test_imr_matches_hand_computation_with_threshold():
    groups = [[0, 1, 2], [3, 4], [5, 6]]
    imr = IntramuscularRegularizer(groups, num_muscles=8, threshold=0.1)
    a = torch.tensor([0.1, 0.5, 0.3, 0.25, 0.35, 0.0, 0.5, 1.0], dtype=torch.float64)
    # group 0: mean 0.3, deviations -0.2, 0.2, 0 -> 0.04 + 0.04 (the 0 is under the threshold)
    # group 1: mean 0.3, deviations +-0.05 -> under 0.1, contributes 0
    # group 2: mean 0.25, deviations +-0.25 -> 2 * 0.0625; muscle 7 is in no group
    assert imr(a).item() == pytest.approx(0.08 + 0.125, abs=1e-12)
    # strict ">": deviations of exactly 0.25 (exact in binary) are not penalised at threshold 0.25
    only_g2 = IntramuscularRegularizer([[5, 6]], num_muscles=8, threshold=0.25)
    assert only_g2(a).item() == 0.0
    assert IntramuscularRegularizer([[5, 6]], 8, threshold=0.2)(a).item() == pytest.approx(0.125)


def test_imr_batched_over_leading_dims_and_overlapping_groups():
    imr = IntramuscularRegularizer([[0, 1], [1, 2]], num_muscles=3, threshold=0.0)
    a = torch.rand(2, 5, 3, dtype=torch.float64)
    hand = ((a[..., 0] - a[..., 1]) ** 2 / 2) + ((a[..., 1] - a[..., 2]) ** 2 / 2)
    torch.testing.assert_close(imr(a), hand)


@pytest.mark.parametrize(
    "groups, match", [([[0, 0]], "no repeats"), ([[]], "non-empty"), ([[0, 5]], r"\[0, 4\]")]
)
def test_imr_rejects_bad_groups(groups, match):
    with pytest.raises(ValueError, match=match):
        IntramuscularRegularizer(groups, num_muscles=5)


# ---------------------------------------------------------------- loss


def test_loss_equals_hand_computation_on_tiny_batch():
    A = torch.tensor(
        [[[100.0, -50.0, 0.0], [0.0, 80.0, 120.0]], [[90.0, -40.0, 10.0], [5.0, 70.0, 100.0]]],
        dtype=torch.float64,
    )
    b = torch.tensor([[1.0, -2.0], [0.5, 0.0]], dtype=torch.float64)
    tau = torch.tensor([[30.0, 60.0], [-10.0, 20.0]], dtype=torch.float64)
    a = torch.tensor([[0.2, 0.5, 0.1], [0.4, 0.1, 0.35]], dtype=torch.float64)
    loss = MCNLoss(
        [[0, 1, 2]], num_muscles=3, w_reg=0.01, w_imr=0.1, imr_threshold=0.1, torque_error_scale=0.01
    )
    terms = loss(a, A, b, tau)

    reg = act = imr = sq_res = sq_tau = 0.0
    for i in range(2):  # plain loops: the second method
        for d in range(2):
            torque = sum(A[i, d, m].item() * a[i, m].item() for m in range(3)) + b[i, d].item()
            reg += ((tau[i, d].item() - torque) / 100.0) ** 2
            sq_res += (tau[i, d].item() - torque) ** 2
            sq_tau += tau[i, d].item() ** 2
        act += sum(a[i, m].item() ** 2 for m in range(3))
        mean = sum(a[i, m].item() for m in range(3)) / 3
        imr += sum((a[i, m].item() - mean) ** 2 for m in range(3) if abs(a[i, m].item() - mean) > 0.1)
    reg, act, imr = reg / 2, act / 2, imr / 2  # means over the batch
    assert terms["loss_regression"].item() == pytest.approx(reg, rel=1e-12)
    assert terms["loss_activation"].item() == pytest.approx(act, rel=1e-12)
    assert terms["loss_imr"].item() == pytest.approx(imr, rel=1e-12)
    assert imr > 0  # sample 0 (mean 0.267) has deviations above the threshold
    assert terms["loss"].item() == pytest.approx(reg + 0.01 * act + 0.1 * imr, rel=1e-12)
    assert relative_torque_error(a, A, b, tau).item() == pytest.approx(math.sqrt(sq_res / sq_tau), rel=1e-12)
    a_exact = torch.linalg.lstsq(A, (tau - b).unsqueeze(-1)).solution.squeeze(-1)
    assert relative_torque_error(a_exact, A, b, tau).item() < 1e-10


# ---------------------------------------------------------------- model


def test_forward_gathers_related_columns_scales_and_bounds_output():
    D, M = 4, 3
    related = torch.tensor([[0, 2], [1, -1], [3, 0]])
    mcn = MuscleCoordinationNetwork(related, D, hidden=[16, 16], input_scale=0.5)
    A = torch.randn(2, 5, D, M)
    hand = torch.stack(
        [
            A[..., 0, 0],
            A[..., 2, 0],
            A[..., 1, 1],
            torch.zeros_like(A[..., 0, 0]),
            A[..., 3, 2],
            A[..., 0, 2],
        ],
        dim=-1,
    )
    torch.testing.assert_close(mcn.reduced_moment_matrix(A) * mcn.gather_mask, hand)

    tau = torch.randn(2, 5, D)
    a = mcn(A, tau)
    assert a.shape == (2, 5, M) and (a >= 0).all() and (a <= 1).all()  # tanh may round to 1 in float32
    x = torch.cat([hand, tau], -1) * 0.5
    torch.testing.assert_close(a, torch.relu(torch.tanh(mcn.mlp(x))))
    junk_padding = hand.reshape(2, 5, M, 2).clone()
    junk_padding[..., 1, 1] = 123.0  # the padded slot of muscle 1 is ignored
    torch.testing.assert_close(mcn.from_reduced(junk_padding, tau), a)

    # exportable (graph capture for torch.compile / AOT), with a dynamic number of simulations
    n = torch.export.Dim("n")
    exported = torch.export.export(mcn, (A[0], tau[0]), dynamic_shapes=({0: n}, {0: n})).module()
    torch.testing.assert_close(exported(A[1], tau[1]), a[1])


@pytest.mark.parametrize(
    "related, match",
    [(torch.tensor([[0, 4]]), r"\[0, 3\]"), (torch.tensor([[0, -2]]), "-1"), (torch.tensor([[0.0]]), "long")],
)
def test_mcn_rejects_bad_related_table(related, match):
    with pytest.raises(ValueError, match=match):
        MuscleCoordinationNetwork(related, num_dofs=4)


def test_related_dofs_from_mask():
    spans = torch.tensor([[1, 0, 1], [0, 0, 1], [1, 1, 0]], dtype=torch.bool)
    assert related_dofs_from_mask(spans).tolist() == [[0, 2], [2, -1], [0, 1]]
    assert related_dofs_from_mask(spans, width=3).tolist() == [[0, 2, -1], [2, -1, -1], [0, 1, -1]]
    with pytest.raises(ValueError, match="width=1"):
        related_dofs_from_mask(spans, width=1)


# ---------------------------------------------------------------- synthetic tuples


def make_muscles(num_dofs: int, num_muscles: int, gen: torch.Generator):
    """Fixed anatomy: DoFs spanned (1-3 per muscle), signed nominal moment arms, max forces."""
    spans = torch.zeros(num_dofs, num_muscles, dtype=torch.bool)
    counts = torch.randint(1, 4, (num_muscles,), generator=gen)
    for m in range(num_muscles):
        spans[torch.randperm(num_dofs, generator=gen)[: counts[m]], m] = True
    sign = torch.where(torch.rand(num_dofs, num_muscles, generator=gen) < 0.5, -1.0, 1.0)
    arm = (0.02 + 0.03 * torch.rand(num_dofs, num_muscles, generator=gen)) * sign * spans
    force = 500.0 + 4500.0 * torch.rand(num_muscles, generator=gen)
    return spans, arm, force


def make_tuples(n: int, arm: torch.Tensor, force: torch.Tensor, gen: torch.Generator) -> TensorDict:
    D, M = arm.shape
    arm_s = arm * (1 + 0.2 * (2 * torch.rand(n, D, M, generator=gen) - 1))
    force_s = force * (1 + 0.2 * (2 * torch.rand(n, 1, M, generator=gen) - 1))
    A = arm_s * force_s
    a_star = 0.6 * torch.rand(n, M, generator=gen)
    b = 5.0 * torch.randn(n, D, generator=gen)
    tau = (A @ a_star.unsqueeze(-1)).squeeze(-1) + b
    return TensorDict({"A": A, "b": b, "tau_mcn": tau}, batch_size=[n])


def _trainer(num_dofs, num_muscles, seed, **cfg_overrides):
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    spans, arm, force = make_muscles(num_dofs, num_muscles, gen)
    mcn = MuscleCoordinationNetwork(related_dofs_from_mask(spans), num_dofs)
    sampler_gen = torch.Generator().manual_seed(seed)
    trainer = MCNTrainer(mcn, MCNConfig(**cfg_overrides), GROUPS, generator=sampler_gen)
    return trainer, arm, force, gen


# ---------------------------------------------------------------- trainer


def test_trainer_metrics_steps_and_input_errors():
    trainer, arm, force, gen = _trainer(6, 12, seed=3, epochs=2, minibatch_size=64)
    tuples = make_tuples(200, arm, force, gen)
    metrics = trainer.update(tuples)
    assert metrics["num_steps"] == 2 * math.ceil(200 / 64) and metrics["num_tuples"] == 200
    keys = ("loss", "loss_regression", "loss_activation", "loss_imr", "relative_torque_error", "grad_norm")
    for key in keys:
        assert math.isfinite(metrics[key]), key
    assert metrics["loss"] == pytest.approx(
        metrics["loss_regression"] + 0.01 * metrics["loss_activation"] + 0.1 * metrics["loss_imr"], rel=1e-5
    )
    assert trainer.update(tuples)["num_steps"] == 2 * math.ceil(200 / 64)  # reused buffer, same passes
    assert trainer.update(tuples[:130])["num_steps"] == 2 * math.ceil(130 / 64)  # new size, new buffer
    with pytest.raises(KeyError, match="tau_mcn"):
        trainer.update(tuples.exclude("tau_mcn"))
    with pytest.raises(ValueError, match=r"tuples\['A'\] has shape"):
        trainer.update(tuples.set("A", tuples["A"][..., :-1]))


def test_trainer_state_dict_roundtrip_continues_identically():
    t1, arm, force, gen = _trainer(6, 12, seed=4, epochs=1, minibatch_size=50, lr=1e-3)
    tuples = make_tuples(150, arm, force, gen)
    t1.update(tuples)
    t2 = MCNTrainer(MuscleCoordinationNetwork(t1.mcn.related, 6), t1.cfg, GROUPS)
    t2.load_state_dict(copy.deepcopy(t1.state_dict()))
    assert t2.num_updates == 1
    t1.generator, t2.generator = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    m1, m2 = t1.update(tuples), t2.update(tuples)
    assert m1 == m2
    for p1, p2 in zip(t1.mcn.parameters(), t2.mcn.parameters(), strict=True):
        torch.testing.assert_close(p1, p2, rtol=0, atol=0)


def _train_and_check(num_dofs, num_muscles, num_tuples, lr, epochs, fine_epochs):
    """Train on a fixed tuple set (paper loss weights, test lr), then 1/10 lr; held-out error."""
    trainer, arm, force, gen = _trainer(
        num_dofs, num_muscles, seed=0, lr=lr, epochs=epochs, minibatch_size=256
    )
    train, held_out = make_tuples(num_tuples, arm, force, gen), make_tuples(2048, arm, force, gen)
    before = trainer.evaluate(held_out)["relative_torque_error"]
    start = time.perf_counter()
    trainer.update(train)
    for group in trainer.optimizer.param_groups:
        group["lr"] = lr / 10
    trainer.cfg.epochs = fine_epochs
    trainer.update(train)
    after = trainer.evaluate(held_out)["relative_torque_error"]
    print(
        f"D={num_dofs} M={num_muscles}: held-out relative torque error {before:.3f} -> {after:.4f} "
        f"in {time.perf_counter() - start:.1f} s"
    )
    return before, after


def test_mcn_learns_below_10_percent_held_out_error_small():
    """12 DoFs x 40 muscles, 4096 tuples, ~10 s on one thread (measured 4.9-5.8 % error)."""
    before, after = _train_and_check(12, 40, 4096, lr=2e-3, epochs=60, fine_epochs=20)
    assert before > 0.5
    assert after < 0.10


@pytest.mark.slow
def test_mcn_learns_below_10_percent_held_out_error_full_size():
    """24 DoFs x 80 muscles (the model's leg size), 8192 tuples, ~30-40 s (measured 7.1-7.7 %)."""
    before, after = _train_and_check(24, 80, 8192, lr=2e-3, epochs=60, fine_epochs=20)
    assert before > 0.5
    assert after < 0.10


def test_make_mcn_uses_config():
    cfg = MCNConfig(hidden=[32, 16])
    mcn = make_mcn(cfg, torch.tensor([[0], [1]]), num_dofs=2)
    widths = [layer.out_features for layer in mcn.mlp if isinstance(layer, torch.nn.Linear)]
    assert widths == [32, 16, 2] and mcn.input_scale == pytest.approx(1 / 200)
    slopes = {layer.negative_slope for layer in mcn.mlp if isinstance(layer, torch.nn.LeakyReLU)}
    assert slopes == {0.2}


def test_no_grad_fast_path_is_bitwise_the_module_forward():
    """Without autograd (env rollouts) the MLP runs as direct F.linear / in-place LeakyReLU
    calls: the same bits as the module call; a forward hook sends it back to the module."""
    related = torch.tensor([[0, 2], [1, -1], [3, 0]])
    mcn = MuscleCoordinationNetwork(related, 4, hidden=[32, 32, 32])
    A, tau = torch.randn(64, 4, 3) * 100, torch.randn(64, 4) * 100
    with_grad = mcn(A, tau)
    assert with_grad.requires_grad
    with torch.no_grad():
        fast = mcn(A, tau)
        assert torch.equal(fast, with_grad.detach()) and (fast > 0).any() and (fast == 0).any()
        seen = []
        handle = mcn.mlp[2].register_forward_hook(lambda mod, inp, out: seen.append(out.shape))
        assert torch.equal(mcn(A, tau), fast) and seen == [torch.Size([64, 32])]
        handle.remove()
