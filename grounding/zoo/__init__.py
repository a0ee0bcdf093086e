"""The field's pretrained grounders on Hugging Face ``transformers`` (the ``zoo`` extra).

Each is registered by name in ``grounding.base`` and imported only when loaded, so ``import grounding``
never needs transformers. Weights come from a local folder written by ``save_pretrained``, or from the Hugging
Face cache (``HF_HOME``) with no request to the hub, or from the hub when it is reachable (``hf.load_pretrained``).
"""
