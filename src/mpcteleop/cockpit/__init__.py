"""``mpcteleop drive``: a browser cockpit that puts a human hand in the 1 kHz loop.

- :mod:`.coupling`: the virtual haptic handle, an operator whose hand force is a spring-damper
  between the page's cursor and the simulated master handle;
- :mod:`.schema`: the messages a page may send, validated before anything uses them;
- :mod:`.pacing`: the wall clock the loop keeps (simulated time never ahead of real time);
- :mod:`.session`: the simulation thread, its controls (reset, pause, switch, record) and frames;
- :mod:`.server`: the Starlette app (page, WebSocket, Origin and Host checks) under uvicorn;
- ``static/``: the page (plain HTML, JS and canvas).

It needs the ``cockpit`` extra (``pip install 'mpcteleop[cockpit]'``).
"""
