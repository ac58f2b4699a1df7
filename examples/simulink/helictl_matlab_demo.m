% helictl_matlab_demo.m: libhelictl from MATLAB with loadlibrary / calllib. Steps the
% paper-sim proposed controller against the library's plant (Euler here for brevity; see
% examples/c/closed_loop.c for RK4) and compares a whole run with helictl_simulate.
%
% Not run here (no MATLAB): see docs/matlab.md.

root = fullfile(fileparts(mfilename('fullpath')), '..', '..');
if ispc, libfile = fullfile(root, 'target', 'release', 'helictl.dll');
elseif ismac, libfile = fullfile(root, 'target', 'release', 'libhelictl.dylib');
else, libfile = fullfile(root, 'target', 'release', 'libhelictl.so'); end
if ~libisloaded('libhelictl')
    loadlibrary(libfile, fullfile(root, 'include', 'helictl.h'), 'alias', 'libhelictl');
end
check = @(status) assert(status == 0, calllib('libhelictl', 'helictl_last_error'));

% Handles are opaque pointers, returned through a pointer-to-pointer argument.
cp = libpointer('voidPtrPtr', libpointer('voidPtr'));
check(calllib('libhelictl', 'helictl_controller_from_file', 'paper-sim', 'proposed', 'sim.duration=5', cp));
ctrl = cp.Value;
pp = libpointer('voidPtrPtr', libpointer('voidPtr'));
check(calllib('libhelictl', 'helictl_plant_new', 'paper-sim', 'sim.duration=5', pp));
plant = pp.Value;

ts = 1e-3; n = 5000;
x = [0.01; 0.01; 0.01; 0.01];
u = libpointer('doublePtr', zeros(2, 1));
v = libpointer('doublePtr', zeros(2, 1));
dx = libpointer('doublePtr', zeros(4, 1));
X = zeros(4, n);
for k = 1:n
    t = (k - 1) * ts;
    X(:, k) = x;
    check(calllib('libhelictl', 'helictl_controller_step', ctrl, t, x, [], u, v));
    for s = 1:4   % 4 Euler substeps of the held voltages
        check(calllib('libhelictl', 'helictl_plant_derivative', plant, t, x, v.Value, dx));
        x = x + ts / 4 * dx.Value;
    end
end

% The library's own run (RK4, as `helictl run`): samples x 16 columns, row-major.
np = libpointer('uint64Ptr', 0);
check(calllib('libhelictl', 'helictl_simulate_samples', 'paper-sim', 'proposed', 'sim.duration=5', np));
N = double(np.Value);
buf = libpointer('doublePtr', zeros(16 * N, 1));
check(calllib('libhelictl', 'helictl_simulate', 'paper-sim', 'proposed', 'sim.duration=5', buf, 16 * N, np));
trace = reshape(buf.Value, 16, N).';   % columns as in trace.csv: t theta psi ...
fprintf('max |theta (Euler loop) - theta (RK4 run)| = %.3e rad\n', max(abs(X(1, :).' - trace(:, 2))));

% Errors are status codes with a message and the field.
bad = calllib('libhelictl', 'helictl_controller_step', libpointer('voidPtr'), 0, x, [], u, v);
fprintf('NULL handle: status %d (%s)\n', bad, calllib('libhelictl', 'helictl_last_error'));

calllib('libhelictl', 'helictl_controller_free', ctrl);
calllib('libhelictl', 'helictl_plant_free', plant);
unloadlibrary('libhelictl');
