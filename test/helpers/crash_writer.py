"""Records a bag until killed: the subject of the crash-recovery tests.

    python crash_writer.py BAG LOG FLUSH_PERIOD_S

Writes std_msgs/String messages '<k>' (k = 0, 1, ...) on /count every ~5 ms with a BagRecorder
whose chunks are flushed every FLUSH_PERIOD_S, and after each write appends ``k monotonic_ns``
to LOG (line buffered: the kernel has it even if this process is killed).
"""

import sys
import time

from hmmapf_ros.bags.mcap_storage import StorageSettings
from hmmapf_ros.bags.recording import BagRecorder
from hmmapf_ros.bags.types import project_typestore


def main(bag_path, log_path, flush_period_s):
    store = project_typestore()
    string = store.types['std_msgs/msg/String']
    bag = BagRecorder(bag_path, storage=StorageSettings(flush_period_s=flush_period_s)).open()
    bag.add_topic('/count', 'std_msgs/msg/String')
    with open(log_path, 'w', buffering=1) as log:
        print('started', flush=True)
        k = 0
        while True:
            data = store.serialize_cdr(string(data=f'{k}' + 'x' * 200), 'std_msgs/msg/String')
            bag.write('/count', time.time_ns(), data)
            log.write(f'{k} {time.monotonic_ns()}\n')
            k += 1
            time.sleep(0.005)


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]))
