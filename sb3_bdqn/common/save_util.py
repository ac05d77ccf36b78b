"""
Which algorithm saved a zip file, and the load that refuses another algorithm's file.

SB3's ``load`` builds the calling class around whatever policy the file holds, so one algorithm's file given to
another loads silently or fails deep inside (``'BDQNPolicy' object has no attribute 'su_net'``). The package's
``save`` records the saving class in the file's data (``saved_by``); files without it (SB3's own, and the package's
before it was recorded) are recognised by their policy class.
"""

import base64
import importlib
import io
import json
import pathlib
import warnings
import zipfile
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import cloudpickle
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.type_aliases import GymEnv

SelfLoad = TypeVar("SelfLoad", bound="CheckedLoadMixin")
PathLike = str | pathlib.Path | io.BufferedIOBase

# The mixin's methods call BaseAlgorithm's through super(): type checkers see that base.
if TYPE_CHECKING:
    _MixinBase = BaseAlgorithm
else:
    _MixinBase = object


def class_path(cls: type) -> str:
    """``module.QualifiedName`` of a class, as ``save`` records it."""
    return f"{cls.__module__}.{cls.__qualname__}"


@dataclass(frozen=True)
class SavedModel:
    """
    What a model file says about its origin, read without loading its tensors.

    :param saved_by: class path of the algorithm that saved it (None: not recorded)
    :param policy_class: its policy class (None: unreadable)
    """

    saved_by: str | None
    policy_class: type | None

    def describe(self) -> str:
        """The saving class in words, for error messages."""
        if self.saved_by is not None:
            return self.saved_by
        owner = _algorithm_of_policy(self.policy_class)
        policy = class_path(self.policy_class) if self.policy_class is not None else "unknown"
        return f"{class_path(owner) if owner else 'an unknown algorithm'} (recognised by its policy class {policy})"


def read_saved_model(path: PathLike, custom_objects: dict[str, Any] | None = None) -> SavedModel:
    """
    Read the saving class and the policy class of a model file (its ``data`` entry only).

    :param path: the file, as SB3's ``load`` takes it (a path with or without ``.zip``, or an open binary file,
        which is left at the position it had)
    :param custom_objects: SB3's ``custom_objects``: a ``policy_class`` given there replaces the stored one
    :return: what could be read; both fields None when the file is no SB3 zip (SB3's load then says so)
    """
    file = open_path(path, "r", verbose=0, suffix="zip")
    start = file.tell()
    try:
        with zipfile.ZipFile(file) as archive:
            data = json.loads(archive.read("data").decode()) if "data" in archive.namelist() else {}
    except (zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError):
        data = {}
    finally:
        if isinstance(path, io.BufferedIOBase):
            file.seek(start)
        else:
            file.close()
    saved_by = data.get("saved_by")
    policy_class = (custom_objects or {}).get("policy_class")
    serialized = data.get("policy_class")
    if policy_class is None and isinstance(serialized, dict) and ":serialized:" in serialized:
        try:
            policy_class = cloudpickle.loads(base64.b64decode(serialized[":serialized:"].encode()))
        except Exception:  # SB3's load reports what cannot be unpickled
            policy_class = None
    return SavedModel(
        saved_by if isinstance(saved_by, str) else None, policy_class if isinstance(policy_class, type) else None
    )


def _resolve(path: str) -> type | None:
    """The class named by a class path, or None if it cannot be imported."""
    module_name, _, name = path.rpartition(".")
    try:
        found = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError):
        return None
    return found if isinstance(found, type) else None


#: (policy base class, the algorithm whose files hold it) as class paths, resolved when needed (the algorithms import
#: this module). A DQN policy does not tell SB3's DQN from DDQN, which shares it: such files are DQN's.
POLICY_FAMILIES = (
    ("sb3_bdqn.bdqn.policies.BDQNPolicy", "sb3_bdqn.bdqn.bdqn.BDQN"),
    ("sb3_bdqn.su.policies.SUPolicy", "sb3_bdqn.su.su.SU"),
    ("stable_baselines3.dqn.policies.DQNPolicy", "stable_baselines3.dqn.dqn.DQN"),
)


def _algorithm_of_policy(policy_class: type | None) -> type[BaseAlgorithm] | None:
    if policy_class is None:
        return None
    for family_path, algorithm_path in POLICY_FAMILIES:
        family, algorithm = _resolve(family_path), _resolve(algorithm_path)
        if family is not None and issubclass(policy_class, family) and algorithm is not None:
            return algorithm  # type: ignore[return-value]
    return None


def saved_algorithm(saved: SavedModel) -> type[BaseAlgorithm] | None:
    """The algorithm class that saved a file: the recorded class, else the one its policy class belongs to."""
    if saved.saved_by is not None:
        recorded = _resolve(saved.saved_by)
        if recorded is not None and issubclass(recorded, BaseAlgorithm):
            return recorded
    return _algorithm_of_policy(saved.policy_class)


def check_saved_model(cls: type[BaseAlgorithm], saved: SavedModel, path: PathLike) -> None:
    """
    Refuse a file that another algorithm saved: its recorded class must be ``cls``, a subclass or a base of it (a
    user's subclass loads the files of the class it extends), else its policy class must be one of ``cls``'s.

    :raises ValueError: naming the class that saved the file and the way to load it
    """
    owner = saved_algorithm(saved)
    if saved.saved_by is not None and owner is not None:
        compatible = issubclass(owner, cls) or issubclass(cls, owner)
    elif saved.saved_by is not None:
        compatible = saved.saved_by == class_path(cls)
    else:
        family = cls.policy_aliases.get("MlpPolicy")
        compatible = saved.policy_class is None or family is None or issubclass(saved.policy_class, family)
    if not compatible:
        way = f"{owner.__name__}.load" if owner is not None else "the class that saved it"
        raise ValueError(
            f"{path} was saved by {saved.describe()}, not by {cls.__name__}: load it with {way}, or with "
            "sb3_bdqn.load(path), which picks the class that saved the file"
        )


def load(path: PathLike, env: GymEnv | None = None, **kwargs: Any) -> BaseAlgorithm:
    """
    Load a model with the class that saved it: BDQN, SU or DDQN (as recorded in files they save), a subclass, or, for
    files that record no class, the algorithm of their policy class (SB3's ``DQN`` for a DQN policy: such a file
    does not tell DQN from DDQN). SB3's ``DQN.load`` does not check the saving class and would build a DQN around
    an SU or BDQN policy: use this function, or the saving class's own ``load``, which refuses other algorithms' files.

    :param path: the file, as SB3's ``load`` takes it
    :param env: the environment, as SB3's ``load`` takes it
    :param kwargs: the other arguments of SB3's ``load``
    :return: the loaded model
    :raises ValueError: if the saving class cannot be found
    """
    saved = read_saved_model(path, kwargs.get("custom_objects"))
    algorithm = saved_algorithm(saved)
    if algorithm is None:
        raise ValueError(f"cannot tell which algorithm saved {path} ({saved.describe()}): load it with its class's load")
    return algorithm.load(path, env=env, **kwargs)


class CheckedLoadMixin(_MixinBase):
    """
    For the package's algorithms: ``save`` records the class (``saved_by``); ``load`` refuses another algorithm's
    file, naming the class that saved it; files that record no class (older ones) may lack the registered buffers
    listed in ``buffers_added_since`` (their values come from the freshly built model, recomputed at the next refresh),
    while a strict ``set_parameters`` that lacks a tensor raises as torch does; settings listed in
    ``retired_settings`` (name: the value whose behaviour was kept; None for the internal state of a retired setting),
    which older files may hold, are dropped from the loaded model, with a warning when their value asked for a
    behaviour that is gone.
    """

    saved_by: str
    #: (object name, state-dict key) of the registered buffers that files recording no class may lack
    buffers_added_since: ClassVar[tuple[tuple[str, str], ...]] = ()
    retired_settings: ClassVar[dict[str, Any]] = {}

    def save(self, path: PathLike, exclude: Any = None, include: Any = None) -> None:
        self.saved_by = class_path(type(self))
        super().save(path, exclude=exclude, include=include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfLoad],
        path: PathLike,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfLoad:
        saved = read_saved_model(path, custom_objects)
        check_saved_model(cls, saved, path)
        if saved.saved_by is None:
            kwargs = {**kwargs, "_file_records_no_class": True}
        model = super().load(  # type: ignore[misc]
            path, env, device, custom_objects, print_system_info, force_reset, **kwargs
        )
        model._drop_retired_settings()
        return model

    def set_parameters(
        self, load_path_or_dict: str | dict[str, Any], exact_match: bool = True, device: th.device | str = "auto"
    ) -> None:
        # Set by load for a file that records no class, read once
        if self.__dict__.pop("_file_records_no_class", False) and isinstance(load_path_or_dict, dict):
            own = self.get_parameters()
            for object_name, key in self.buffers_added_since:
                saved = load_path_or_dict.get(object_name)
                if isinstance(saved, dict) and key not in saved:
                    saved[key] = own[object_name][key]
        super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)

    def _drop_retired_settings(self) -> None:
        for name, kept in self.retired_settings.items():
            if name not in self.__dict__:
                continue
            value = self.__dict__.pop(name)
            if kept is not None and value != kept:
                warnings.warn(
                    f"the loaded file sets {name}={value!r}, which {type(self).__name__} no longer offers: the model "
                    f"continues as with {name}={kept!r}"
                )
