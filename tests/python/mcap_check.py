"""Read run.mcap files with the `mcap` package from PyPI (a reader nobody here wrote),
record by record in file order (`log_time_order=False`: nothing is buffered to sort).

Usage: mcap_check.py FILE...   Prints one JSON object: per file, its channels (schema
name, encoding, message count, first and last log time in ns) as the non-seeking reader
sees them record by record, whether the file was read to its end, and, if not, the error
that stopped it (a file cut short by a crash ends in a torn record).
"""

import json
import sys

from mcap.reader import NonSeekingReader


def read(path):
    channels = {}
    error = None
    with open(path, "rb") as f:
        try:
            for schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                c = channels.setdefault(
                    channel.topic,
                    {
                        "schema": schema.name if schema else "",
                        "encoding": channel.message_encoding,
                        "count": 0,
                        "first": message.log_time,
                        "last": message.log_time,
                        "ascending": True,
                    },
                )
                c["count"] += 1
                if message.log_time < c["last"]:
                    c["ascending"] = False
                c["last"] = message.log_time
        except Exception as e:  # a torn tail: report what came before it
            error = f"{type(e).__name__}: {e}"
    return {"channels": channels, "complete": error is None, "error": error}


print(json.dumps({p: read(p) for p in sys.argv[1:]}))
