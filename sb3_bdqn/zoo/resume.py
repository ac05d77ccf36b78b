"""
Pausing a zoo training run and resuming it later, for runs longer than the time a machine is held.

``sb3-bdqn-train --resumable ...`` pauses on SIGTERM: training stops after the next episode end (before the step that
would start the next one, so a single-env run loses no step: :class:`PauseOnSignal`), the replay buffer is saved as
``replay_buffer.pkl`` (where the zoo's ``-i`` looks for it) and :data:`PAUSED_FILE` records the steps done and the
state of the callbacks that have one (``state_dict`` / ``load_state_dict``, as
:class:`~sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved`); then the zoo saves the model as after a Ctrl-C.

The same command with ``-i <run folder>/<ENV>.zip`` resumes it in a new run folder, up to the same ``-n`` (the run's
total budget). The step and episode counters continue (:class:`ContinueStepCount`), and with them every schedule
keyed to them: BDQN's and SU's posterior and Thompson periods, learning-rate and exploration schedules. The callbacks
get their state and their call counts back, so that periodic ones (the zoo's evaluations and checkpoints) keep their
schedule. Without :data:`PAUSED_FILE` next to the model, ``-i`` keeps the zoo's meaning: train a loaded agent afresh
for ``-n`` steps.

A resumed run is the same algorithm with the same data, not the same random numbers: the zoo seeds the resumed
process as it seeded the first one, and the environment starts a new episode.
"""

from __future__ import annotations

import json
import pickle
import signal
import threading
import zlib
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

#: Written into the run folder when a run pauses
PAUSED_FILE = "paused.json"
#: The replay buffer of a paused run, the name the zoo's ``-i`` loads
REPLAY_BUFFER_FILE = "replay_buffer.pkl"


def stateful_callbacks(callbacks: Sequence[BaseCallback]) -> list[BaseCallback]:
    """
    :param callbacks: callbacks, as the zoo passes them to ``learn`` (lists are searched recursively)
    :return: those with ``state_dict`` and ``load_state_dict``, in order
    """
    found: list[BaseCallback] = []
    for callback in callbacks:
        if isinstance(callback, CallbackList):
            found += stateful_callbacks(callback.callbacks)
        elif hasattr(callback, "state_dict") and hasattr(callback, "load_state_dict"):
            found.append(callback)
    return found


def load_callback_states(callbacks: Sequence[BaseCallback], states: Sequence[dict[str, Any]]) -> None:
    """
    Give each stateful callback the state saved by its counterpart at the pause.

    :param callbacks: the resumed run's callbacks
    :param states: :data:`PAUSED_FILE`'s ``callbacks`` entries (``{"class": qualname, "state": ...}``)
    :raises ValueError: when the stateful callbacks differ from the paused run's (in class or order)
    """
    targets = stateful_callbacks(callbacks)
    saved = [entry["class"] for entry in states]
    current = [type(callback).__qualname__ for callback in targets]
    if saved != current:
        raise ValueError(f"the paused run had the stateful callbacks {saved}, this one has {current}: resume it with its own")
    for callback, entry in zip(targets, states, strict=True):
        callback.load_state_dict(entry["state"])  # type: ignore[attr-defined]


def read_paused(model_path: str | Path) -> dict[str, Any] | None:
    """
    :param model_path: a saved model (``-i``)
    :return: the content of the :data:`PAUSED_FILE` next to it, None when there is none (not a paused run)
    """
    path = Path(model_path).parent / PAUSED_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def save_replay_buffer(buffer: ReplayBuffer, path: Path) -> None:
    """
    Pickle a replay buffer as SB3's ``save_replay_buffer`` does (``load_replay_buffer`` and the zoo's ``-i`` read
    it), but with only its filled rows, zlib-compressed. SB3 allocates a buffer's arrays at full capacity and the
    pages stay unallocated until written, while a plain pickle writes, and its loading allocates, every row (17 GB for
    1e6 Deep Sea observations of 46 x 46 floats, a quarter of them filled). Compressed, sparse observations shrink
    by two to three orders of magnitude (one-hot Deep Sea states: about 12 bytes a row at N = 100), image frames
    several-fold. Unpickled, each array again has its full capacity, zeros past the filled rows, decompressed in
    place: loading needs the memory of the filled rows once, not twice.

    :param buffer: the buffer (``ReplayBuffer`` or ``DictReplayBuffer``; any array attribute with ``buffer_size``
        rows, or dict of them, is stored by its filled rows)
    :param path: the file
    """
    # One row past pos: with optimize_memory_usage it holds the latest transition's next observation
    n_rows = buffer.buffer_size if buffer.full else min(buffer.pos + 1, buffer.buffer_size)
    replaced: dict[str, Any] = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray) and value.shape[:1] == (buffer.buffer_size,):
            replaced[name] = value
        elif (
            isinstance(value, dict)
            and value
            and all(isinstance(item, np.ndarray) and item.shape[:1] == (buffer.buffer_size,) for item in value.values())
        ):
            replaced[name] = value
    try:
        for name, value in replaced.items():
            if isinstance(value, dict):
                setattr(buffer, name, {key: _FilledRows(item, n_rows) for key, item in value.items()})
            else:
                setattr(buffer, name, _FilledRows(value, n_rows))
        with open(path, "wb") as file:
            pickle.dump(buffer, file, protocol=pickle.HIGHEST_PROTOCOL)
    finally:
        for name, value in replaced.items():
            setattr(buffer, name, value)


#: Bytes compressed or decompressed at a time: bounds the memory beyond the array itself
_CHUNK_BYTES = 1 << 26


class _FilledRows:
    """An array pickled by its first ``n_rows`` rows, compressed; it unpickles to the whole array (:func:`_unpack`)."""

    def __init__(self, array: np.ndarray, n_rows: int) -> None:
        self.array = array
        self.n_rows = n_rows

    def __reduce__(self) -> tuple[Any, ...]:
        raw = _raw_bytes(np.ascontiguousarray(self.array[: self.n_rows])).data
        compressor = zlib.compressobj()
        packed = [compressor.compress(raw[start : start + _CHUNK_BYTES]) for start in range(0, len(raw), _CHUNK_BYTES)]
        packed.append(compressor.flush())
        return _unpack, (self.array.shape, self.array.dtype.str, self.n_rows, b"".join(packed))


def _raw_bytes(array: np.ndarray) -> np.ndarray:
    """The bytes of a C-contiguous array, as a flat uint8 view (no copy)."""
    return array.reshape(-1).view(np.uint8)


def _unpack(shape: tuple[int, ...], dtype: str, n_rows: int, packed: bytes) -> np.ndarray:
    array = np.zeros(shape, dtype=np.dtype(dtype))  # untouched pages take no memory
    target = _raw_bytes(array[:n_rows])
    decompressor = zlib.decompressobj()
    written = 0
    pending: bytes = packed
    while not decompressor.eof:
        out = decompressor.decompress(pending, _CHUNK_BYTES)
        if not out and not decompressor.unconsumed_tail:
            break
        target[written : written + len(out)] = np.frombuffer(out, dtype=np.uint8)
        written += len(out)
        pending = decompressor.unconsumed_tail
    if written != target.size or not decompressor.eof:
        raise ValueError(f"a paused replay buffer's array is truncated: {written} of {target.size} bytes")
    return array


class ContinueStepCount(BaseCallback):
    """
    Sets a resumed model's step and episode counters back to the paused run's as ``learn()`` starts.

    The zoo calls ``learn(n)``, which resets the counters (``reset_num_timesteps=True``) before it initialises the
    callbacks; this one then restores them, before any other callback or schedule reads them. With ``n`` the run's
    total budget that is what ``learn(n - num_timesteps, reset_num_timesteps=False)`` would do.

    :param num_timesteps: steps the paused run had done
    :param episode_num: episodes it had finished
    """

    def __init__(self, num_timesteps: int, episode_num: int) -> None:
        super().__init__()
        self.resume_timesteps = int(num_timesteps)
        self.resume_episode_num = int(episode_num)

    def _init_callback(self) -> None:
        self.model.num_timesteps = self.resume_timesteps
        self.model._num_timesteps_at_start = self.resume_timesteps
        self.model._episode_num = self.resume_episode_num

    def _on_step(self) -> bool:
        return True


class TrainingPaused(KeyboardInterrupt):
    """Raised by :class:`PauseOnSignal` to end ``learn()``; the zoo catches it as a Ctrl-C and saves the model."""


class PauseOnSignal(BaseCallback):
    """
    Runs the zoo's callbacks and, once a pause signal has arrived, ends training where the last step ended an episode,
    before the next step: it saves what resuming needs (the replay buffer and :data:`PAUSED_FILE`) and raises
    :class:`TrainingPaused`, which the zoo's ``learn`` catches as it catches a Ctrl-C, and then saves the model.

    It stops at the start of a rollout, not in a step, because SB3 drops the transition of a step at which a callback
    ends training: so the last episode is stored whole and no step is lost (with several environments, the unfinished
    episodes of the others are). With ``train_freq`` in episodes every rollout starts an episode; with ``train_freq``
    in steps the pause waits for a rollout that starts an episode. It wraps the other callbacks so that a step at which
    one of them ends training (e.g. a Deep Sea run solved) finishes the run instead of pausing it.

    :param save_path: the zoo's run folder
    :param callbacks: the zoo's callbacks
    :param signals: the signals that pause (installed while training, in the main thread only)
    """

    def __init__(
        self, save_path: str | Path, callbacks: Sequence[BaseCallback] = (), signals: Sequence[int] = (signal.SIGTERM,)
    ) -> None:
        super().__init__()
        self.save_path = Path(save_path)
        self.inner = CallbackList(list(callbacks))
        self.signals = tuple(signals)
        #: Whether a pause signal arrived
        self.requested = False
        #: Whether the run paused
        self.paused = False
        self._episode_ended = True  # learn() starts on reset environments
        self._previous: dict[int, Any] = {}
        self._ended = False

    def _init_callback(self) -> None:
        self.inner.init_callback(self.model)

    def _request(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def _on_training_start(self) -> None:
        if threading.current_thread() is threading.main_thread():
            self._previous = {signum: signal.signal(signum, self._request) for signum in self.signals}
        self.inner.on_training_start(self.locals, self.globals)

    def _on_rollout_start(self) -> None:
        if self.requested and self._episode_ended:
            self.pause()
            raise TrainingPaused(f"paused at step {self.model.num_timesteps}")
        self.inner.on_rollout_start()

    def _on_step(self) -> bool:
        dones = self.locals.get("dones")
        self._episode_ended = dones is not None and bool(np.any(dones))
        return self.inner.on_step()

    def _on_rollout_end(self) -> None:
        self.inner.on_rollout_end()

    def _on_training_end(self) -> None:
        if self._ended:  # after a finished learn(), the zoo calls its first callback's on_training_end again
            return
        self._ended = True
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self.inner.on_training_end()

    def update_child_locals(self, locals_: dict[str, Any]) -> None:
        self.inner.update_locals(locals_)

    def pause(self) -> None:
        """Save the replay buffer and :data:`PAUSED_FILE`."""
        self.save_path.mkdir(parents=True, exist_ok=True)
        buffer = getattr(self.model, "replay_buffer", None)
        if buffer is not None:  # off-policy algorithms; on-policy ones need only the model
            save_replay_buffer(buffer, self.save_path / REPLAY_BUFFER_FILE)
        states = [
            {"class": type(callback).__qualname__, "state": callback.state_dict()}  # type: ignore[attr-defined]
            for callback in stateful_callbacks(self.inner.callbacks)
        ]
        record = {
            "num_timesteps": int(self.model.num_timesteps),
            "episode_num": int(self.model._episode_num),
            "callbacks": states,
        }
        (self.save_path / PAUSED_FILE).write_text(json.dumps(record, indent=2))
        self.paused = True
