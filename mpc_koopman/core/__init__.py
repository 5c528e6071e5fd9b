"""What every layer uses: errors, argument checks, name registries, files, and :class:`Task`.

- :mod:`.errors`: the exception classes (one family, ``ValueError``/``TypeError`` subclasses);
- :mod:`.validation`: argument checks that name the argument and what was expected;
- :mod:`.registry`: name -> class registries and spec strings (``"magnitude:delta=0.3"``);
- :mod:`.io`: atomic writes and checked readers;
- :mod:`.task`: what the toolkit knows of a scenario.

Nothing here imports another layer of ours.
"""
