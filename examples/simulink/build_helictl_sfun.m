% build_helictl_sfun.m: generates, compiles and wraps the S-function sfun_helictl with the
% Legacy Code Tool. Run from examples/simulink after building the library:
%
%   cargo build --release --locked -p helictl-capi     (in the repository root)
%
% Not run here (no MATLAB): see docs/matlab.md.

root = fullfile(pwd, '..', '..');
def = legacy_code('initialize');
def.SFunctionName = 'sfun_helictl';
def.HeaderFiles   = {'helictl.h', 'helictl_sfun.h'};
def.SourceFiles   = {'helictl_sfun.c'};
def.IncPaths      = {fullfile(root, 'include'), pwd};
def.SrcPaths      = {pwd};
def.LibPaths      = {fullfile(root, 'target', 'release')};
if ispc
    lib = 'helictl.dll.lib';
else
    lib = 'libhelictl.a';   % static: nothing to install beside the model
end
def.HostLibFiles   = {lib};
def.TargetLibFiles = {lib};

% Parameters: p1 = scenario name or path (uint8 codes), p2 = controller name (uint8 codes,
% empty for the scenario's first). Inputs: u1 = t (from a Clock block), u2 = measurement
% [theta psi theta_dot psi_dot], u3 = reference [q_d q_d' q_d'' q_d'''] (8), u4 = use u3
% (0 or 1). Outputs: y1 = u_cmd (2), y2 = v_app (2). work1 holds the handle (PWork).
def.StartFcnSpec     = ['void helictl_sfun_start(void **work1, uint8 p1[], ' ...
                        'int32 size(p1, 1), uint8 p2[], int32 size(p2, 1))'];
def.OutputFcnSpec    = ['void helictl_sfun_output(void *work1, double u1, double u2[4], ' ...
                        'double u3[8], double u4, double y1[2], double y2[2])'];
def.TerminateFcnSpec = 'void helictl_sfun_terminate(void *work1)';
def.SampleTime = 'parameterized';   % the block's last parameter: Ts = 0.001 for paper-sim
def.Options.language = 'C';
def.Options.useTlcWithAccel = false;  % one instance state per block, no re-entrancy issue

legacy_code('sfcn_cmex_generate', def);
legacy_code('compile', def, {'-lpthread', '-ldl', '-lm'});
legacy_code('sfcn_tlc_generate', def);   % for Simulink Coder / QUARC code generation
legacy_code('rtwmakecfg_generate', def);
legacy_code('slblock_generate', def);    % a new model with the block
