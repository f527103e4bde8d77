"""Port of SB3's ``tests/test_save_load.py`` (DLR-RM/stable-baselines3, master at e05d2db, for the 2.9 release
line) to the five tabular algorithms. SB3 is MIT licensed; see README.md in this folder.

Not ported, as they involve no algorithm (SB3's own ``save_util``): ``test_open_file_str_pathlib``,
``test_open_file``.
"""

import base64
import json
import os
import tempfile
import warnings
import zipfile
from collections import OrderedDict
from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.envs import IdentityEnv
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import DummyVecEnv

from tests.sb3_suite.common import ALGOS, table_kwargs

MODEL_LIST = ALGOS


def select_env(model_class) -> gym.Env:
    """
    Selects an environment with the correct action space as DQN only supports discrete action space
    """
    # SB3: IdentityEnv(10) for DQN, IdentityEnvBox for the others; all five take discrete actions
    return IdentityEnv(10)


def rand_like(param: th.Tensor) -> th.Tensor:
    """SB3's ``th.rand_like``, which has no integer version: the visit counts get random counts instead."""
    return th.rand_like(param) if param.is_floating_point() else th.randint_like(param, 1, 1_000_000)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_save_load(tmp_path, model_class):
    """
    Test if 'save' and 'load' saves and loads model correctly
    and if 'get_parameters' and 'set_parameters' and work correctly.

    ''warning does not test function of optimizer parameter load

    :param model_class: (BaseAlgorithm) A RL model
    """

    env = DummyVecEnv([lambda: select_env(model_class)])

    kwargs = {"learning_rate": 1e-3, **table_kwargs(model_class)}  # QHat: max_reward, IdentityEnv's reward 1

    # create model
    model = model_class("TabularPolicy", env, verbose=1, **kwargs)
    model.learn(total_timesteps=128)

    env.reset()
    observations = np.concatenate([env.step([env.action_space.sample()])[0] for _ in range(10)], axis=0)

    # Get parameters of different objects
    # deepcopy to avoid referencing to tensors we are about to modify
    original_params = deepcopy(model.get_parameters())

    # Test different error cases of set_parameters.
    # Test that invalid object names throw errors
    invalid_object_params = deepcopy(original_params)
    invalid_object_params["I_should_not_be_a_valid_object"] = "and_I_am_an_invalid_tensor"
    with pytest.raises(ValueError, match="is an invalid object name"):
        model.set_parameters(invalid_object_params, exact_match=True)
    with pytest.raises(ValueError, match="is an invalid object name"):
        model.set_parameters(invalid_object_params, exact_match=False)

    # Test that exact_match catches when something was missed.
    missing_object_params = {k: v for k, v in list(original_params.items())[:-1]}
    with pytest.raises(ValueError, match="Names of parameters do not match"):
        model.set_parameters(missing_object_params, exact_match=True)

    # Test that exact_match catches when something inside state-dict
    # is missing but we have exact_match.
    missing_state_dict_tensor_params = {}
    for object_name in original_params:
        object_params = {}
        missing_state_dict_tensor_params[object_name] = object_params
        # Skip last item in state-dict
        for k, v in list(original_params[object_name].items())[:-1]:
            object_params[k] = v
    with pytest.raises(RuntimeError, match=r"Missing key\(s\) in state_dict"):
        # PyTorch load_state_dict throws RuntimeError if strict but
        # invalid state-dict.
        model.set_parameters(missing_state_dict_tensor_params, exact_match=True)

    # Test that parameters do indeed change.
    random_params = {}
    for object_name, params in original_params.items():
        # Do not randomize optimizer parameters (custom layout)
        if "optim" in object_name:
            random_params[object_name] = params
        else:
            # Again, skip the last item in state-dict
            random_params[object_name] = OrderedDict(
                (param_name, rand_like(param)) for param_name, param in list(params.items())[:-1]
            )

    # Update model parameters with the new random values
    model.set_parameters(random_params, exact_match=False)

    new_params = model.get_parameters()
    # Check that all params except the final item in each state-dict are different.
    for object_name in original_params:
        # Skip optimizers (no valid comparison with just th.allclose)
        if "optim" in object_name:
            continue
        # state-dicts use ordered dictionaries, so key order
        # is guaranteed.
        last_key = list(original_params[object_name].keys())[-1]
        for k in original_params[object_name]:
            if k == last_key:
                # Should be same as before
                assert th.allclose(original_params[object_name][k], new_params[object_name][k]), (
                    "Parameter changed despite not included in the loaded parameters."
                )
            else:
                # Should be different
                assert not th.allclose(original_params[object_name][k], new_params[object_name][k]), (
                    "Parameters did not change as expected."
                )

    params = new_params

    # get selected actions
    selected_actions, _ = model.predict(observations, deterministic=True)

    # Check
    model.save(tmp_path / "test_save.zip")
    del model

    # Check if the model loads as expected for every possible choice of device:
    for device in ["auto", "cpu", "cuda"]:
        if get_device(device).type != "cpu":
            continue  # the table always lives on the CPU, whatever device is asked (README)
        model = model_class.load(str(tmp_path / "test_save.zip"), env=env, device=device)

        # check if the model was loaded to the correct device
        assert model.device.type == get_device(device).type
        assert model.policy.device.type == get_device(device).type

        # check if params are still the same after load
        new_params = model.get_parameters()

        # Check that all params are the same as before save load procedure now
        for object_name in new_params:
            # Skip optimizers (no valid comparison with just th.allclose)
            if "optim" in object_name:
                continue
            for key in params[object_name]:
                assert new_params[object_name][key].device.type == get_device(device).type
                assert th.allclose(params[object_name][key].to("cpu"), new_params[object_name][key].to("cpu")), (
                    "Model parameters not the same after save and load."
                )

        # check if model still selects the same actions
        new_selected_actions, _ = model.predict(observations, deterministic=True)
        assert np.allclose(selected_actions, new_selected_actions, 1e-4)

        # check if learn still works
        model.learn(total_timesteps=128)

        del model

    # Check that loading after compiling works, see GH#2137
    model = model_class.load(tmp_path / "test_save.zip")
    model.policy = th.compile(model.policy)
    model.save(tmp_path / "test_save.zip")
    model_class.load(tmp_path / "test_save.zip")

    # clear file from os
    os.remove(tmp_path / "test_save.zip")


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_set_env(tmp_path, model_class):
    """
    Test if set_env function does work correct

    :param model_class: (BaseAlgorithm) A RL model
    """

    # use discrete for DQN
    env = DummyVecEnv([lambda: select_env(model_class)])
    env2 = DummyVecEnv([lambda: select_env(model_class)])
    env3 = select_env(model_class)
    env4 = DummyVecEnv([lambda: select_env(model_class) for _ in range(2)])

    kwargs = table_kwargs(model_class)  # SB3: learning_starts / train_freq (off-policy), n_steps (on-policy)

    # create model
    model = model_class("TabularPolicy", env, **kwargs)
    # learn
    model.learn(total_timesteps=64)

    # change env
    model.set_env(env2, force_reset=True)
    # Check that last obs was discarded
    assert model._last_obs is None
    # learn again
    model.learn(total_timesteps=64, reset_num_timesteps=True)
    assert model.num_timesteps == 64

    # change env test wrapping
    model.set_env(env3)
    # learn again
    model.learn(total_timesteps=64)

    # num_env must be the same
    with pytest.raises(AssertionError, match="number of environments to be set is different"):
        model.set_env(env4)

    # Keep the same env, disable reset
    model.set_env(model.get_env(), force_reset=False)
    assert model._last_obs is not None
    # learn again
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 2 * 64

    current_env = model.get_env()
    model.save(tmp_path / "test_save.zip")
    del model
    # Check that we can keep the number of timesteps after loading
    # Here the env kept its state so we don't have to reset
    model = model_class.load(tmp_path / "test_save.zip", env=current_env, force_reset=False)
    assert model._last_obs is not None
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 3 * 64

    del model
    # We are changing the env, the env must reset but we should keep the number of timesteps
    model = model_class.load(tmp_path / "test_save.zip", env=env3, force_reset=True)
    assert model._last_obs is None
    model.learn(total_timesteps=64, reset_num_timesteps=False)
    assert model.num_timesteps == 3 * 64

    del model
    # Load the model with a different number of environments
    model = model_class.load(tmp_path / "test_save.zip", env=env4)
    model.learn(total_timesteps=64)

    # Clear saved file
    os.remove(tmp_path / "test_save.zip")


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_exclude_include_saved_params(tmp_path, model_class):
    """
    Test if exclude and include parameters of save() work

    :param model_class: (BaseAlgorithm) A RL model
    """
    env = DummyVecEnv([lambda: select_env(model_class)])

    # create model, set verbose as 2, which is not standard
    model = model_class("TabularPolicy", env, verbose=2, **table_kwargs(model_class))

    # Check if exclude works
    model.save(tmp_path / "test_save", exclude=["verbose"])
    del model
    model = model_class.load(str(tmp_path / "test_save.zip"))
    # check if verbose was not saved
    assert model.verbose != 2

    # set verbose as something different then standard settings
    model.verbose = 2
    # Check if include works
    model.save(tmp_path / "test_save", exclude=["verbose"], include=["verbose"])
    del model
    # Load with custom objects
    custom_objects = dict(learning_rate=2e-5, dummy=1.0)
    model = model_class.load(
        str(tmp_path / "test_save.zip"),
        custom_objects=custom_objects,
        print_system_info=True,
    )
    assert model.verbose == 2
    # Check that the custom object was taken into account
    assert model.learning_rate == custom_objects["learning_rate"]
    # Check that only parameters that are here already are replaced
    assert not hasattr(model, "dummy")

    # clear file from os
    os.remove(tmp_path / "test_save.zip")


@pytest.mark.skip(reason="SAC's entropy coefficient (log_ent_coef), a torch variable; a table has none")
def test_save_load_pytorch_var():
    pass


@pytest.mark.skip(reason="CnnPolicy on an image env: a network; the table takes no images")
def test_save_load_env_cnn():
    pass


@pytest.mark.skip(reason="save/load_replay_buffer: the table learns on-line and keeps no replay buffer")
def test_save_load_replay_buffer():
    pass


@pytest.mark.skip(reason="a warning about the memory-efficient replay buffer; the table keeps no replay buffer")
def test_warn_buffer():
    pass


# SB3 also runs "CnnPolicy" and use_sde=True here; neither applies to a table (a network's policy, gSDE noise), so
# only the table's own policy is parametrized.
@pytest.mark.parametrize("model_class", MODEL_LIST)
@pytest.mark.parametrize("policy_str", ["TabularPolicy"])
def test_save_load_policy(tmp_path, model_class, policy_str):
    """
    Test saving and loading policy only.

    :param model_class: (BaseAlgorithm) A RL model
    :param policy_str: (str) Name of the policy.
    """
    kwargs = dict(learning_rate=1e-3, **table_kwargs(model_class))

    env = select_env(model_class)

    env = DummyVecEnv([lambda: env])

    # create model
    model = model_class(policy_str, env, verbose=1, **kwargs)
    model.learn(total_timesteps=128)

    env.reset()
    observations = np.concatenate([env.step([env.action_space.sample()])[0] for _ in range(10)], axis=0)

    policy = model.policy
    policy_class = policy.__class__

    # Get dictionary of current parameters
    params = deepcopy(policy.state_dict())

    # Modify all parameters to be random values
    random_params = {param_name: rand_like(param) for param_name, param in params.items()}

    # Update model parameters with the new random values
    policy.load_state_dict(random_params)

    new_params = policy.state_dict()
    # Check that all params are different now
    for k in params:
        assert not th.allclose(params[k], new_params[k]), "Parameters did not change as expected."

    params = new_params

    # get selected actions
    selected_actions, _ = policy.predict(observations, deterministic=True)

    # Save and load policy
    policy.save(tmp_path / "policy.pkl")

    del policy

    policy = policy_class.load(tmp_path / "policy.pkl")

    # check if params are still the same after load
    new_params = policy.state_dict()

    # Check that all params are the same as before save load procedure now
    for key in params:
        assert th.allclose(params[key], new_params[key]), "Policy parameters not the same after save and load."

    # check if model still selects the same actions
    new_selected_actions, _ = policy.predict(observations, deterministic=True)
    assert np.allclose(selected_actions, new_selected_actions, 1e-4)

    # clear file from os
    os.remove(tmp_path / "policy.pkl")


@pytest.mark.skip(reason="SB3's CnnPolicy and use_sde=True variants of test_save_load_policy: a network, gSDE noise")
def test_save_load_policy_cnn_or_sde():
    pass


@pytest.mark.skip(reason="DQN's q_net, a network; the table is the policy itself (test_save_load_policy)")
def test_save_load_q_net():
    pass


@pytest.mark.skip(reason="a policy network above 2 GB (TD3, marked expensive in SB3); a table has no network")
def test_save_load_large_model():
    pass


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_load_invalid_object(tmp_path, model_class):
    # See GH Issue #1122 for an example
    # of invalid object loading
    path = str(tmp_path / "ppo_pendulum.zip")
    env_id = "CartPole-v1"  # SB3: PPO on Pendulum-v1
    model_class("TabularPolicy", env_id, learning_rate=lambda _: 1.0, **table_kwargs(model_class, env_id)).save(path)

    with zipfile.ZipFile(path, mode="r") as archive:
        json_data = json.loads(archive.read("data").decode())

    # Intentionally corrupt the data
    serialization = json_data["learning_rate"][":serialized:"]
    base64_object = base64.b64decode(serialization.encode())
    new_bytes = base64_object.replace(b"CodeType", b"CodeTyps")
    base64_encoded = base64.b64encode(new_bytes).decode()
    json_data["learning_rate"][":serialized:"] = base64_encoded
    serialized_data = json.dumps(json_data, indent=4)

    with open(tmp_path / "data", "w") as f:
        f.write(serialized_data)
    # Replace with the corrupted file
    # probably doesn't work on windows
    os.system(f"cd {tmp_path}; zip ppo_pendulum.zip data")
    with pytest.warns(UserWarning, match=r"custom_objects"):
        model_class.load(path)
    # Load with custom object, no warnings
    with warnings.catch_warnings(record=True) as record:
        model_class.load(path, custom_objects=dict(learning_rate=lambda _: 1.0))
    assert len(record) == 0


@pytest.mark.skip(reason="DQN's target_update_interval: a target network; the table bootstraps from itself")
def test_dqn_target_update_interval():
    pass


# Turn warnings into errors
@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_no_resource_warning(tmp_path, model_class):
    # Check behavior of save/load
    # see https://github.com/DLR-RM/stable-baselines3/issues/1751

    # check that files are properly closed
    # Create a PPO agent and save it
    kwargs = table_kwargs(model_class, "CartPole-v1")
    model_class("TabularPolicy", "CartPole-v1", device="cpu", **kwargs).save(tmp_path / "dqn_cartpole")
    model_class.load(tmp_path / "dqn_cartpole", device="cpu")

    model_class("TabularPolicy", "CartPole-v1", device="cpu", **kwargs).save(str(tmp_path / "dqn_cartpole"))
    model_class.load(str(tmp_path / "dqn_cartpole"), device="cpu")

    # Do the same but in memory, should not close the file
    with tempfile.TemporaryFile() as fp:
        model_class("TabularPolicy", "CartPole-v1", device="cpu", **kwargs).save(fp)
        model_class.load(fp, device="cpu")
        assert not fp.closed

    # SB3 goes on with the same checks for save/load_replay_buffer: test_no_resource_warning_replay_buffer


@pytest.mark.skip(reason="second half of SB3's test_no_resource_warning: save/load_replay_buffer; no replay buffer")
def test_no_resource_warning_replay_buffer():
    pass


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_cast_lr_schedule(tmp_path, model_class):
    # See GH#1900
    env_id = "CartPole-v1"  # SB3: PPO on Pendulum-v1
    model = model_class(
        "TabularPolicy", env_id, learning_rate=lambda t: t * np.sin(1.0), **table_kwargs(model_class, env_id)
    )
    # Note: for recent version of numpy, np.float64 is a subclass of float
    # so we need to use type here
    # assert isinstance(model.lr_schedule(1.0), float)
    assert type(model.lr_schedule(1.0)) is float
    assert np.allclose(model.lr_schedule(0.5), 0.5 * np.sin(1.0))
    model.save(tmp_path / "ppo.zip")
    model = model_class.load(tmp_path / "ppo.zip")
    assert type(model.lr_schedule(1.0)) is float
    assert np.allclose(model.lr_schedule(0.5), 0.5 * np.sin(1.0))


@pytest.mark.skip(reason="policy_kwargs net_arch=None: a network's architecture; the table has none")
def test_save_load_net_arch_none():
    pass


@pytest.mark.skip(reason="DQN models saved before SB3 2.4 with target network parameters; no network here")
def test_save_load_no_target_params():
    pass


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_save_load_backward_compatible(tmp_path, model_class):
    """
    Test that lambdas are working when saving/loading models.
    See GH#2115
    """

    env = DummyVecEnv([lambda: IdentityEnv(10)])  # SB3: IdentityEnvBox(-1, 1) for PPO

    # SB3 also passes PPO's clip_range=lambda _: 0.3 and checks it after loading: no clip range in a table
    # (test_save_load_backward_compatible_clip_range)
    model = model_class("TabularPolicy", env, learning_rate=lambda _: 0.001, **table_kwargs(model_class))
    model.learn(total_timesteps=100)

    model.save(tmp_path / "test_schedule_safe.zip")

    model = model_class.load(tmp_path / "test_schedule_safe.zip", env=env)

    assert model.learning_rate(0) == 0.001
    assert model.learning_rate.__name__ == "<lambda>"


@pytest.mark.skip(reason="the clip_range half of SB3's test_save_load_backward_compatible; a table has no clip range")
def test_save_load_backward_compatible_clip_range():
    pass


@pytest.mark.skip(reason="PPO's clip_range schedule (FloatSchedule of ConstantSchedule); a table has no clip range")
def test_save_load_clip_range_portable():
    pass
