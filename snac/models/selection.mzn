% AOI Selection: the constraint model of snac/selection.py (its docstring has the equations).
% AOIs 1..n; node n+1 is the UAV. Run twice: phase 1 maximises the expected EOIs found (F), phase 2
% minimises the earliness term (E) among the plans with F >= min_found. Globals are included one by
% one: `include "globals.mzn"` hits a library bug in Debian's MiniZinc 2.6.4 (DESIGN.md).
include "subcircuit.mzn";

int: n;                              % candidate AOIs
int: H;                              % remaining time (s)
array[1..n] of int: T;               % time to sweep the unseen part of each AOI (s), <= H
array[1..n] of int: r;               % discovery rate, 1/10^4 EOI per second
array[1..n] of int: q;               % earliness weight, 1/10^3 EOI
array[1..n] of int: d0;              % travel time from the UAV to each AOI (s)
array[1..n, 1..n] of int: d;         % travel time between AOIs (s)
int: phase;                          % 1: maximise F; 2: minimise E subject to F >= min_found
int: min_found;

int: uav = n + 1;
array[1..n + 1] of var 1..n + 1: succ;           % succ[i] = i: AOI i is not visited
array[1..n] of var bool: visited;
array[1..n] of var 0..H: t;                      % exploration time
array[1..n] of var 0..H: s;                      % exploration start

constraint subcircuit(succ);
constraint forall(i in 1..n)(visited[i] <-> succ[i] != i);
constraint forall(i in 1..n)(visited[i] -> succ[uav] != uav);
constraint forall(i in 1..n)(t[i] <= T[i] /\ s[i] + t[i] <= H);
constraint forall(i in 1..n)(visited[i] -> t[i] >= 1);
constraint forall(i in 1..n)(not visited[i] -> (t[i] = 0 /\ s[i] = 0));
constraint forall(i in 1..n where r[i] = 0 \/ d0[i] >= H)(not visited[i]);
constraint forall(j in 1..n)(succ[uav] = j -> s[j] = d0[j]);
constraint forall(i, j in 1..n where i != j)(succ[i] = j -> s[j] = s[i] + t[i] + d[i, j]);

% implied by the start times, but a much stronger bound: exploring and travelling fit in H
array[1..n, 1..n + 1] of int: dx = array2d(1..n, 1..n + 1, [if j <= n then d[i, j] else 0 endif | i in 1..n, j in 1..n + 1]);
array[1..n + 1] of int: d0x = d0 ++ [0];
constraint sum(i in 1..n)(t[i]) + d0x[succ[uav]] + sum(i in 1..n)(dx[i, succ[i]]) <= H;

var int: found = sum(i in 1..n)(r[i] * t[i]);
var int: early = sum(i in 1..n)(q[i] * s[i]);
constraint found >= min_found;
solve maximize (if phase = 1 then found else -early endif);
