"""MCAP logging and offline review.

Modules (one concept each):

- `hil.logs.schemas`  topics and JSON schemas (frames, decoded signals, events, node internals)
- `hil.logs.frames`   raw frames <-> ``hil.CanFrame`` JSON records
- `hil.logs.writer`   `LogWriter` (non-blocking, background thread) and signal handlers
- `hil.logs.sink`     the writer thread's half: queue items to MCAP records
- `hil.logs.chunks`   `ChunkedWriter`, the MCAP file writer under the sink (cheap per message)
- `hil.logs.fastdecode` ``/decoded/*`` records compiled per DBC message (no cantools per frame)
- `hil.logs.logproc`  the sink in a child process (``LogWriter(process=True)``)
- `hil.logs.canio`    python-can ``.mcap`` plugin (`MCAPWriter`, `MCAPReader`)
- `hil.logs.reader`   `LogFile` for review; bad files -> `LogFileError`
- `hil.logs.recover`  rebuild a readable file from a truncated one
- `hil.logs.dbcs`     DBCs from paths or attachments, `FrameDecoder`
- `hil.logs.info`, `hil.logs.decode`, `hil.logs.export`, `hil.logs.plots`, `hil.logs.replay`
  the ``hil log`` review commands
- `hil.logs.outputs` their output paths, checked first: an MCAP log is never overwritten

Importing this package imports nothing heavy; import the modules you need.
"""
