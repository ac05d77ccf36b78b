"""Pausing a zoo run on SIGTERM and resuming it (sb3_bdqn.zoo.resume), alone and through the sweep harness."""

from __future__ import annotations

import json
import os
import pickle
import signal
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("rl_zoo3")

from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor, load_results

from sb3_bdqn.zoo import benchmark, train_main
from sb3_bdqn.zoo.resume import PAUSED_FILE, REPLAY_BUFFER_FILE, PauseOnSignal, TrainingPaused

ROOT = Path(__file__).resolve().parent.parent
#: The folder of ``signal_callback.SignalAt``, which sends the SIGTERM at a given step
SIGNALS = Path(__file__).parent / "fixtures" / "resume"
STOP = "{'sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved': {'thresholds': [0.01]}}"  # never met here


def su_deep_sea(*extra: str) -> list[str]:
    """SU with its DeepSea preset at N = 4, 200 steps (50 episodes), logs in ./logs."""
    args = ["--algo", "su", "--env", "DeepSea-v0", "--env-kwargs", "size:4", "-n", "200", "--seed", "0", "-f", "logs"]
    return [*args, "--eval-freq", "-1", "--verbose", "0", "--num-threads", "1", *extra]


def signal_at(*steps: int, callbacks: str = STOP) -> list[str]:
    signals = ", ".join(f"{{'signal_callback.SignalAt': {{'step': {step}}}}}" for step in steps)
    return ["-params", f"callback:[{callbacks}, {signals}]"]


def bad_episodes(*folders: Path) -> int:
    return int(sum(load_results(str(folder))["bad_episode"].sum() for folder in folders))


def test_a_paused_run_resumes_with_its_counters_and_callback_state(tmp_path, monkeypatch):
    """
    SIGTERM pauses at the next episode end (N = 4: step 64 after a signal at 62), saving the replay buffer and the
    counters; ``-i`` resumes it and the counters go on (the second signal, at 121, pauses at 124: 31 episodes
    counted on top of the first part's 16 by the stopping callback), up to the same -n.
    """
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(SIGNALS))
    first, second, third = (tmp_path / "logs" / "su" / f"DeepSea-v0_{k}" for k in (1, 2, 3))

    train_main(su_deep_sea("--resumable", *signal_at(62, 121)))
    paused = json.loads((first / PAUSED_FILE).read_text())
    assert paused["num_timesteps"] == 64 and paused["episode_num"] == 16
    assert paused["callbacks"] == [
        {"class": "StopWhenDeepSeaSolved", "state": {"n_episodes": 16, "n_bad": bad_episodes(first)}}
    ]
    assert (first / REPLAY_BUFFER_FILE).is_file() and (first / "DeepSea-v0.zip").is_file()
    assert load_results(str(first))["l"].sum() == 64  # nothing lost: it paused at an episode end

    train_main(su_deep_sea("--resumable", "-i", str(first / "DeepSea-v0.zip"), *signal_at(62, 121)))
    paused = json.loads((second / PAUSED_FILE).read_text())
    assert paused["num_timesteps"] == 124 and paused["episode_num"] == 31
    assert paused["callbacks"][0]["state"] == {"n_episodes": 31, "n_bad": bad_episodes(first, second)}

    train_main(su_deep_sea("-i", str(second / "DeepSea-v0.zip"), *signal_at(62, 121)))
    assert not (third / PAUSED_FILE).exists()
    from sb3_bdqn.su import SU

    assert SU.load(third / "DeepSea-v0.zip").num_timesteps == 200
    assert sum(len(load_results(str(folder))) for folder in (first, second, third)) == 50

    # Bad resumes are refused, naming what is wrong
    with pytest.raises(ValueError, match=r"-n 100: the paused run .* has done 124 steps"):
        train_main([*su_deep_sea("-i", str(second / "DeepSea-v0.zip"), *signal_at(62)), "-n", "100"])
    with pytest.raises(ValueError, match=r"stateful callbacks \['StopWhenDeepSeaSolved'\], this one has \[\]"):
        train_main(su_deep_sea("-i", str(second / "DeepSea-v0.zip"), "-params", "callback:[]"))


class SignalAndStopAt(BaseCallback):
    """Sends SIGTERM at step ``step`` and, with ``stop``, ends training at that step (as a solved Deep Sea run)."""

    def __init__(self, step: int, stop: bool) -> None:
        super().__init__()
        self.step, self.stop = step, stop

    def _on_step(self) -> bool:
        if self.num_timesteps == self.step:
            os.kill(os.getpid(), signal.SIGTERM)
            return not self.stop
        return True


@pytest.mark.parametrize("stop", [False, True])
def test_the_pause_waits_for_an_episode_end_and_yields_to_a_stop(tmp_path, stop):
    """
    Outside the zoo, the pause ends learn() with TrainingPaused at the first rollout start after an episode end
    (nothing of the last episode is dropped from the replay buffer); a callback that ends training at the step of the
    signal wins: learn() returns and nothing is saved.
    """
    model = DQN("MlpPolicy", Monitor(gym.make("CartPole-v1")), learning_starts=10, buffer_size=1000, seed=0)
    pause = PauseOnSignal(tmp_path, [SignalAndStopAt(15, stop)])
    before = signal.getsignal(signal.SIGTERM)
    if stop:
        model.learn(500, callback=pause)
        assert not pause.paused and not (tmp_path / PAUSED_FILE).exists()
        assert model.num_timesteps == 15
    else:
        with pytest.raises(TrainingPaused):
            model.learn(500, callback=pause)
        episode_ends = np.cumsum(model.env.get_attr("get_episode_lengths")[0]())
        paused = json.loads((tmp_path / PAUSED_FILE).read_text())
        assert paused["num_timesteps"] == min(end for end in episode_ends if end >= 15) == model.num_timesteps
        assert paused["episode_num"] == len(episode_ends)
        assert model.replay_buffer.pos == model.num_timesteps  # every step stored
    pause.on_training_end()
    assert signal.getsignal(signal.SIGTERM) == before  # the handler is the pause's during training only


def test_a_paused_sweep_resumes_its_runs(tmp_path, monkeypatch):
    """
    SIGTERM to the harness (sent by the training process itself at steps 123 and 203) pauses the run at the first
    rollout start that is an episode start (DQN's preset trains every 4 steps, episodes last 5: steps 140 and 220); the
    same command resumes it, up to its budget. Only the latest pause keeps a replay buffer; the finished run folder
    has the parts' Monitor files, the evaluations on their uninterrupted schedule, the summed wall clock, and no
    replay buffer.
    """
    monkeypatch.setenv("PYTHONPATH", str(SIGNALS))
    out = tmp_path / "bench"
    args = ["--algos", "dqn", "--envs", "DeepSea-v0@size=5", "--seeds", "0", "-n", "300", "--eval-freq", "100"]
    args += ["--eval-episodes", "2", "--conf-dir", str(ROOT / "benchmarks" / "hyperparams"), "--out", str(out)]
    args += ["--bootstrap-reps", "100", "--", "-params", "learning_starts:100", "target_update_interval:50"]
    signals = ", ".join(f"{{'signal_callback.SignalAt': {{'step': {step}, 'parent': True}}}}" for step in (123, 203))
    args += [f"callback:[{signals}]"]
    [run] = benchmark.plan(benchmark.make_parser().parse_args(args[: args.index("--")]))

    assert benchmark.main(args) == 1
    results = pd.read_csv(out / "results.csv")
    assert list(results["status"]) == ["paused (rerun to resume)"] and list(results["timesteps"]) == [140]
    assert not run.finished and run.paused_model() is not None
    assert (run.paused_model().parent / REPLAY_BUFFER_FILE).is_file()

    # The counter goes on from 140: the signal at 123 does not come again, the one at 203 pauses at 220
    assert benchmark.main(args) == 1
    first, second = run.zoo_dirs()
    assert json.loads((second / PAUSED_FILE).read_text())["num_timesteps"] == 220
    assert (second / REPLAY_BUFFER_FILE).is_file() and not (first / REPLAY_BUFFER_FILE).exists()  # superseded
    results = pd.read_csv(out / "results.csv")
    assert list(results["timesteps"]) == [220] and list(results["episodes"]) == [44]  # both parts' episodes

    assert benchmark.main(args) == 0
    results = pd.read_csv(out / "results.csv")
    assert list(results["status"]) == ["done"]
    assert list(results["timesteps"]) == [300] and list(results["episodes"]) == [60]
    monitors = sorted(path.name for path in run.run_dir.glob("*monitor.csv"))
    assert monitors == ["0.monitor.csv", "part1.0.monitor.csv", "part2.0.monitor.csv"]
    assert load_results(str(run.run_dir))["l"].sum() == 300
    timesteps, returns = benchmark.load_evaluations(run.run_dir)
    np.testing.assert_array_equal(timesteps, [100, 200, 300])
    assert returns.shape == (3, 2)
    assert not list(run.run_dir.rglob(REPLAY_BUFFER_FILE)) and not list(run.run_dir.rglob(PAUSED_FILE))
    marker = json.loads((run.run_dir / benchmark.MARKER).read_text())
    assert marker["parts"] == 3 and marker["wall_clock_s"] == pytest.approx(results["wall_clock_s"].iloc[0])
    assert not run.staging_dir.exists()
    assert (run.run_dir / "train.log").read_text().count("--resumable") == 3  # the parts' commands, appended


@pytest.mark.parametrize("steps", [37, 1300])
def test_the_replay_buffer_is_saved_by_its_filled_rows(tmp_path, steps):
    """The pause's pickle holds the filled rows only, and loads (SB3's load_replay_buffer) to the same buffer."""
    from sb3_bdqn.zoo.resume import save_replay_buffer

    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=10_000, buffer_size=1000, seed=0)
    model.learn(steps)
    save_replay_buffer(model.replay_buffer, tmp_path / "buffer.pkl")
    model.save_replay_buffer(tmp_path / "plain.pkl")
    filled = min(steps, 1000) / 1000
    assert (tmp_path / "buffer.pkl").stat().st_size < (filled + 0.05) * (tmp_path / "plain.pkl").stat().st_size
    loaded = DQN("MlpPolicy", "CartPole-v1", buffer_size=1000)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        np.testing.assert_array_equal(getattr(loaded.replay_buffer, name), getattr(model.replay_buffer, name), err_msg=name)
    assert (loaded.replay_buffer.pos, loaded.replay_buffer.full) == (model.replay_buffer.pos, model.replay_buffer.full)
    assert isinstance(model.replay_buffer.observations, np.ndarray)  # the saved buffer is left as it was


def test_sparse_observations_are_compressed_and_a_truncated_file_is_an_error(tmp_path, monkeypatch):
    """One-hot rows (Deep Sea's) compress by orders of magnitude, across chunks, and a cut file fails loudly."""
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.save_util import load_from_pkl

    from sb3_bdqn.zoo import resume

    monkeypatch.setattr(resume, "_CHUNK_BYTES", 4096)  # many chunks each way
    size = 20
    space = gym.spaces.Box(0, 1, (size * size,), np.float32)
    buffer = ReplayBuffer(5000, space, gym.spaces.Discrete(2), optimize_memory_usage=True, handle_timeout_termination=False)
    rng = np.random.default_rng(0)
    for step in range(3000):
        obs = np.zeros((1, size * size), np.float32)
        obs[0, (step % size) * size + rng.integers(step % size + 1)] = 1
        buffer.add(obs, obs, np.array([rng.integers(2)]), np.array([0.0]), np.array([step % size == size - 1]), [{}])
    path = tmp_path / "buffer.pkl"
    resume.save_replay_buffer(buffer, path)
    filled_bytes = 3000 * size * size * 4
    assert path.stat().st_size < filled_bytes / 50
    loaded = load_from_pkl(path)
    for name in ("observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(buffer, name), err_msg=name)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises((pickle.UnpicklingError, EOFError, ValueError)):  # pickle's, or ours inside an array
        load_from_pkl(path)
    _, (shape, dtype, n_rows, packed) = resume._FilledRows(buffer.observations, 3000).__reduce__()
    with pytest.raises(ValueError, match="truncated"):
        resume._unpack(shape, dtype, n_rows, packed[: len(packed) // 2])
