"""The Leap gesture scheme (DESIGN.md §9): left hand commands, right hand positions.

Modules: ``features`` (finger bending angles), ``hand`` (synthetic hand, gesture library,
transition poses), ``gestures`` (tied-GMM classifier with a vectorised scorer), ``training``
(paper-protocol training / evaluation; the shipped default model
``data/default_gestures.npz``, rebuilt by ``teleop gestures train --out …``), ``protocol``
(Leap WebSocket JSON v6), ``pipeline`` (frames -> debounced events and ``hands`` samples),
``operator`` (the simulated two-handed operator) and ``planner`` (its task logic),
``sources`` (``leap-sim``, ``leap-ws``), ``mapper`` (``incremental``, with GMM/GMR
reproduction from ``reproduction``), ``feedback`` (``vibrotactile``), ``cli``
(``teleop gestures``). Heavy libraries (scikit-learn, websockets) are imported only where
used.
"""
