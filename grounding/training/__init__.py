"""Training and experiment code for the HiFi-CS decoder and the small CLIP; not needed to run a grounder.

- ``pretrain_clip``: ``hifics-sim pretrain-clip``, the small CLIP trained contrastively on the simulator's renders.
- ``features``: the frozen CLIP's cached activations that the decoder trains on.
- ``train`` and ``train_cli``: the decoder's training loop and ``hifics-sim train-grounder``.
- ``recolour``: ``hifics-sim recolour-dataset``, recoloured copies of an exported split's objects.
- ``relation_pairs``: training queries with a size or position word, each beside its swapped twin.

``image_prior``, ``sentence_encoder`` and ``sim_clip`` stay in ``grounding`` because the inference code of the
registered grounders imports them, and the product never imports this package (``grounding.training`` may import
``grounding``, never the other way round).
"""
