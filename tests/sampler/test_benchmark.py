"""benchmark_sampler: prints and writes wall time and peak memory; other-T rows are marked timing-only."""
import csv


def test_benchmark_rows_and_timing_only_schedule(trained, tmp_path, capsys):
    from dexgrasp_sampler.benchmark import main
    out = tmp_path / 'bench.csv'
    assert main(['--checkpoint', str(trained['final']), '--hands', 'ezgripper', '--num-grasps', '4',
                 '--ddim-steps', '3', '--runs', 'ddim', 'ddpm100', 'ddpm7', '--repeats', '2',
                 '--threads', '1', '--object', 'contactdb+cube_medium', '--out', str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [(r['sampler'], r['T'], r['network_evaluations']) for r in rows] == [
        ('ddim3', '100', '3'), ('ddpm', '100', '100'), ('ddpm', '7', '7')]
    assert [r['weights'] for r in rows] == ['checkpoint', 'checkpoint', 'timing-only (untrained)']
    for row in rows:
        assert float(row['wall_s']) > 0 and float(row['wall_s']) <= float(row['median_wall_s'])
        assert float(row['peak_rss_mib']) > 100                 # a loaded torch process, not a counter reset
    printed = capsys.readouterr().out
    assert 'timing-only' in printed and 'few-step target 50 grasps/s' in printed


def test_benchmark_times_the_guidance_modes_beside_the_plain_sampler(trained, tmp_path):
    from dexgrasp_sampler.benchmark import main
    out = tmp_path / 'bench.csv'
    assert main(['--checkpoint', str(trained['final']), '--hands', 'ezgripper', '--num-grasps', '4',
                 '--ddim-steps', '3', '--runs', 'ddim', '--guidance', 'none', 'guided+refine',
                 '--repeats', '1', '--threads', '1', '--object', 'contactdb+cube_medium',
                 '--out', str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r['sampler'] for r in rows] == ['ddim3', 'ddim3+guided+refine']
