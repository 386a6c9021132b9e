"""experiments/profile_update.py's phases: the named scopes reach the compiled HLO, and its parser reads them."""

import collections
import os
import sys

import jax

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))

import profile_update  # noqa: E402
from profile_update import PHASES, phase_of_instructions  # noqa: E402

from d2ac_jax.config import TrainConfig  # noqa: E402
from d2ac_jax.trainer import make_train  # noqa: E402


def test_parser_on_hand_written_hlo():
    hlo = "\n".join([
        '  %fusion.12 = f32[8,32]{1,0} fusion(%p.1), kind=kLoop, calls=%fused_computation.3, '
        'metadata={op_name="jit(f)/while/body/transpose(jvp(critic_grad))/target_pass/dot_general" stack_frame_id=4}',
        '  ROOT dot.3 = f32[8,8]{1,0} dot(p.0, p.1), lhs_contracting_dims={1}, rhs_contracting_dims={0}, '
        'metadata={op_type="dot" op_name="jit(f)/vmap()/target_pass/MLP_0/dot_general"}',
        "  %copy.7 = f32[8]{0} copy(%p.2)",
        "HloModule jit_f, is_scheduled=true",
    ])
    assert phase_of_instructions(hlo) == {"fusion.12": "critic_grad", "dot.3": "target_pass", "copy.7": "other"}


def test_kernel_phase_matches_instruction_names():
    phases = {"loop_add_fusion.3": "target_pass", "custom-call.1": "critic_grad"}
    assert profile_update.kernel_phase({"name": "k", "args": {"hlo_op": "%custom-call.1"}}, phases) == "critic_grad"
    assert profile_update.kernel_phase({"name": "loop_add_fusion_3", "args": {}}, phases) == "target_pass"
    assert profile_update.kernel_phase({"name": "memcpy", "args": {}}, phases) == "unattributed"


def test_trainer_hlo_has_every_phase():
    cfg = TrainConfig(env="point", algo="d2ac", obs_delay="constant:1", episode_length=10, num_envs=2,
                      hidden=(8, 8), batch_size=4, buffer_size=100, warmup_steps=20, updates_per_step=2)
    trainer = make_train(cfg)
    state = jax.eval_shape(trainer.init, jax.random.key(0))
    hlo = jax.jit(lambda s: trainer.run(s, 1)).lower(state).compile().as_text()
    by_instruction = phase_of_instructions(hlo)
    counts = collections.Counter(by_instruction.values())
    for phase in PHASES:
        assert counts[phase] > 0, (phase, counts)
    assert any(v == "target_pass" and (k.startswith("dot") or "fusion" in k) for k, v in by_instruction.items())
