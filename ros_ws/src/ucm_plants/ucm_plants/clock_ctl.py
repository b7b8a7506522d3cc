"""Step a live simulation from another terminal (there is no ``ros2`` CLI in the wheels).

Usage::

    python -m ucm_plants.clock_ctl pause | resume | step | state | reset
    python -m ucm_plants.clock_ctl step N       # N ticks, then pause
    python -m ucm_plants.clock_ctl until T      # run until sim time T [s], then pause

``pause``/``resume``/``step``/``state``/``reset`` call the clock's std_srvs/Trigger services
``/sim_clock/{pause,resume,step,get_state,reset}`` (``--namespace NS`` first:
``/NS/sim_clock/...``); ``step N`` sets the live parameter
``step_ticks``; ``until`` sets the clock's live parameter ``pause_at``
through the standard ``/sim_clock/set_parameters`` service and then resumes. Use the run's
``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from std_srvs.srv import Trigger

CLOCK_NODE = '/sim_clock'


def _call(node, srv_type, name: str, request, timeout: float = 5.0):
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise RuntimeError(f'service {name} not available (is a run going, same ROS_DOMAIN_ID?)')
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if future.result() is None:
        raise RuntimeError(f'service {name} did not answer within {timeout:g} s')
    return future.result()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    clock_node = CLOCK_NODE
    if len(argv) >= 2 and argv[0] == '--namespace':
        ns = '/' + argv[1].strip('/') if argv[1].strip('/') else ''
        clock_node, argv = f'{ns}{CLOCK_NODE}', argv[2:]
    if not argv or argv[0] not in ('pause', 'resume', 'step', 'state', 'until', 'reset'):
        print(
            'usage: python -m ucm_plants.clock_ctl [--namespace NS] '
            'pause|resume|step [N]|state|until T|reset',
            file=sys.stderr,
        )
        return 2
    rclpy.init()
    node = rclpy.create_node('ucm_clock_ctl')
    try:
        if argv[0] == 'until':
            if len(argv) != 2:
                print('clock_ctl: `until` needs the sim time T [s]', file=sys.stderr)
                return 2
            value = ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=float(argv[1])
            )
            request = SetParameters.Request(parameters=[Parameter(name='pause_at', value=value)])
            result = _call(node, SetParameters, f'{clock_node}/set_parameters', request)
            if not result.results[0].successful:
                print(f'clock_ctl: {result.results[0].reason}', file=sys.stderr)
                return 1
            argv = ['resume']
        elif argv[0] == 'step' and len(argv) == 2:
            if not argv[1].isdigit():
                print(
                    f'clock_ctl: `step N` needs a tick count >= 0, got {argv[1]!r}',
                    file=sys.stderr,
                )
                return 2
            value = ParameterValue(
                type=ParameterType.PARAMETER_INTEGER, integer_value=int(argv[1])
            )
            request = SetParameters.Request(parameters=[Parameter(name='step_ticks', value=value)])
            result = _call(node, SetParameters, f'{clock_node}/set_parameters', request)
            ok = result.results[0].successful
            print(f'stepping {argv[1]} ticks' if ok else f'clock_ctl: {result.results[0].reason}')
            return 0 if ok else 1
        service = 'get_state' if argv[0] == 'state' else argv[0]
        answer = _call(node, Trigger, f'{clock_node}/{service}', Trigger.Request())
        print(answer.message, file=sys.stdout if answer.success else sys.stderr)
        return 0 if answer.success else 1
    except (RuntimeError, ValueError) as exc:
        print(f'clock_ctl: {exc}', file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
