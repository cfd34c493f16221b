"""Learning runs you can watch: a TensorBoard writer and a Jupyter live plot.

A *watcher* receives the events of one learning run, one entry point per
event (:class:`RunWatcher`): the start (with the LQR reference), each policy
snapshot (its score and the exploration rate ε), each policy improvement (its
QP time) and the end. :func:`snapshot_callback` turns a watcher into the
``callback`` of :meth:`lqrl.learning.loop.OnlineLearner.learn`, scoring each
snapshot on the problem's model while the run goes on;
:func:`lqrl.training.run_experiment` takes a watcher and also reports the
plant scores and QP times when the run ends.

- :class:`~lqrl.watch.tensorboard.TensorBoardWriter`: event files for
  TensorBoard (the optional extra ``lqrl[tensorboard]``, tensorboardX), as
  ``lqrl train --tensorboard DIR`` and ``lqrl reproduce --tensorboard DIR``
  write them; :func:`~lqrl.watch.tensorboard.read_scalars` reads them back.
- :class:`~lqrl.watch.live.LiveCurve`: the learning curve in a Jupyter
  notebook, redrawn in place at every snapshot.
"""

from lqrl.watch.base import RunWatcher, epsilon_at, snapshot_callback

__all__ = ["RunWatcher", "epsilon_at", "snapshot_callback"]
