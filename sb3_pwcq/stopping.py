"""The operator's stop: Ctrl-C (SIGINT), SIGTERM or a hardware e-stop ends learning at once, cleanly.

On a real robot the operator must be able to stop at any moment, and a stop must not cost what was learned.
:class:`OperatorStop` is an SB3 callback that, when asked,

1. commands standstill at once: it calls the env's ``stop_motion()`` (if the env has one) from the signal
   handler itself, without waiting for the step in progress (for an env in this process; a
   ``SubprocVecEnv``'s pipe is busy with the step, so it gets the call after the step), and again after the
   step in progress and when ``learn()`` ends, so that the last command the robot got is standstill, whatever
   the step in progress sent; a real robot's env sends its motors zero there. It runs inside a signal
   handler, between any two lines of the step: it must not wait for a lock the step holds;
2. ends learning after the step in progress: its ``on_step`` returns False, so ``learn()`` returns with the
   table consistent (the step's update is in, nothing is half done), and an exploitation trial in progress
   is abandoned (:class:`~sb3_pwcq.protocol.ExploitationTrials` polls :meth:`OperatorStop.is_requested`).

What happens to what was learned is the checkpoints' business (:mod:`sb3_pwcq.checkpoints`).

    stop = OperatorStop(e_stop=lambda: robot.e_stop_pressed())  # a predicate polled every step
    with stop.catching_signals():                              # SIGINT and SIGTERM request a stop
        model.learn(30_000, callback=[stop, protocol])
    if stop.requested:
        print(f"stopped by {stop.requested}")

Outside ``learn()`` (recording demonstrations, measuring the reference controllers) a signal raises
``KeyboardInterrupt`` as usual: nothing learned is in memory there. A second signal while a stop is pending
raises ``KeyboardInterrupt`` too: the way out if an env hangs in a step.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from types import FrameType

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

#: the signals :meth:`OperatorStop.catching_signals` turns into a stop
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class OperatorStop(BaseCallback):
    """Stops learning at the step in progress when a signal arrives or the e-stop predicate says so.

    :param e_stop: a predicate polled after every env step (and every step of an exploitation trial), e.g.
        a hardware e-stop button's state; True stops as a signal does. An env with an ``e_stop_pressed()``
        method is polled the same way without being named here (so ``sb3-pwcq train`` honours a robot's
        button). None: signals, and the env's own button if it has one.
    :param verbose: 1 prints the stop
    """

    def __init__(self, e_stop: Callable[[], bool] | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.e_stop = e_stop
        self.requested: str | None = None  #: what stopped learning (``"SIGINT"``, ``"SIGTERM"``, ``"e-stop"``), or None
        self.signal_number: int | None = None  #: the signal that stopped it, if one did
        self._learning = False
        self._env_e_stop: Callable[[], bool] | None = None  # the env's own e_stop_pressed(), if it has one

    # ------------------------------------------------------------------ asking for a stop
    def request(self, reason: str, in_handler: bool = False) -> None:
        """Stop: the robot is commanded to stand still now, learning ends after the step in progress."""
        if self.requested is None:
            self.requested = reason
            if self.verbose:
                print(f"operator stop ({reason}): the robot is commanded to stand still")
        self._stop_motion(in_handler)

    def is_requested(self) -> bool:
        """Whether a stop was asked for (polling the e-stop predicate): what an exploitation trial polls."""
        if self.requested is None and (
            (self.e_stop is not None and self.e_stop()) or (self._env_e_stop is not None and self._env_e_stop())
        ):
            self.request("e-stop")
        return self.requested is not None

    def _stop_motion(self, in_handler: bool = False) -> None:
        env = self.training_env if self._learning else None
        if env is None or (in_handler and not isinstance(env, DummyVecEnv)):  # a subprocess: after the step
            return
        for index in range(env.num_envs):
            if env.has_attr("stop_motion"):  # an env without the hook: nothing to call
                env.env_method("stop_motion", indices=[index])

    # ------------------------------------------------------------------ signals
    @contextlib.contextmanager
    def catching_signals(self, signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[OperatorStop]:
        """Within the block, each of ``signals`` requests a stop while ``learn()`` runs (else it raises
        ``KeyboardInterrupt``); the previous handlers come back afterwards. Main thread only (Python's rule)."""
        previous = {number: signal.getsignal(number) for number in signals}
        for number in signals:
            signal.signal(number, self._handle)
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)

    def _handle(self, number: int, frame: FrameType | None) -> None:
        if not self._learning or self.requested is not None:
            raise KeyboardInterrupt(signal.Signals(number).name)
        self.signal_number = number
        # a second signal must not cut the zero command short: it waits until the command is sent
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self.request(signal.Signals(number).name, in_handler=True)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    # ------------------------------------------------------------------ the callback
    def _on_training_start(self) -> None:
        self._learning = True
        try:  # looked up once: the bound method is what is polled every step
            self._env_e_stop = self.training_env.get_attr("e_stop_pressed", indices=[0])[0]
        except AttributeError:
            self._env_e_stop = None

    def _on_training_end(self) -> None:
        if self.requested is not None:  # whatever the last step or trial step sent, the robot stands
            self._stop_motion()
        self._learning = False

    def _on_step(self) -> bool:
        if self.is_requested():
            self._stop_motion()  # the step in progress may have sent a command after the handler's zero
            return False
        return True


class EStopPressed(RuntimeError):
    """A run was to continue on a robot whose e-stop is pressed."""


def refuse_pressed_e_stop(env: gym.Env) -> None:
    """Before a resumed run sends anything (a reset, a command): refuse while the env's e-stop is pressed.

    :raises EStopPressed: if ``env`` (or a wrapper) has ``e_stop_pressed()`` and it says True
    """
    try:
        pressed = env.get_wrapper_attr("e_stop_pressed")
    except AttributeError:
        return
    if pressed():
        raise EStopPressed("the e-stop is pressed: nothing was sent to the robot; release it, then resume again.")
