"""The toolkit every method uses and no method owns: arrays per domain and their normalisers
(:mod:`~xrobot.core.data`), batch sampling (:mod:`~xrobot.core.sampling`), the seed, device and
thread choices (:mod:`~xrobot.core.runtime`), the checkpoint format and the loaded-policy interface
(:mod:`~xrobot.core.checkpoint`), and the latent probe that diagnoses a trained model
(:mod:`~xrobot.core.probe`).

Arrays only: imports no method, no domain and no simulator. Import from the submodules (this
package's ``__init__`` loads nothing, so that ``xrobot.core.data`` costs no torch import of the
others).
"""
