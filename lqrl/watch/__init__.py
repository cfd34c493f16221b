"""Learning runs you can watch: a TensorBoard writer and a Jupyter live plot.

A *watcher* receives the events of one learning run, one entry point per
event (:class:`RunWatcher`): the start (with the LQR reference), each policy
snapshot (its scores and the exploration rate ε), each policy improvement (its
QP time) and the end. :class:`~lqrl.watch.callbacks.WatcherCallback` is the run
callback (:mod:`lqrl.learning.callbacks`) that tells a watcher of all of them
while the run goes on, scoring each snapshot on the problem's model and, with
an :class:`~lqrl.watch.callbacks.EvalCallback`, on a plant of its own;
:func:`snapshot_callback` is the short form for the model scores;
:func:`lqrl.training.run_experiment` takes a watcher and reports the rest when
the run ends.

- :class:`~lqrl.watch.tensorboard.TensorBoardWriter`: event files for
  TensorBoard (the optional extra ``lqrl[tensorboard]``, tensorboardX), as
  ``lqrl train --tensorboard DIR`` and ``lqrl reproduce --tensorboard DIR``
  write them; :func:`~lqrl.watch.tensorboard.read_scalars` reads them back.
- :class:`~lqrl.watch.live.LiveCurve`: the learning curve in a Jupyter
  notebook, redrawn in place at every snapshot.
"""

from lqrl._lazy import lazy_attributes

#: The public names and the modules that define them (imported at first use).
_API: dict[str, str] = {
    "RunWatcher": "lqrl.watch.base",
    "epsilon_at": "lqrl.watch.base",
    "replay": "lqrl.watch.base",
    "snapshot_callback": "lqrl.watch.base",
    "EvalCallback": "lqrl.watch.callbacks",
    "WatcherCallback": "lqrl.watch.callbacks",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
